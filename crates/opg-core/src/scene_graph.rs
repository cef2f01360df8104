//! The object scene graph (paper §III-B, design.md §4.2): the occupancy grid and its distance
//! field, rooms and doorways, supporters and regular objects, and their relations.
//!
//! - [`grid`] — the 2D occupancy grid and the exact Euclidean distance field.
//! - [`occupancy`] — building the grid from structure points and the trajectory.
//! - [`rooms`] — interior, watershed room segmentation, doorways.
//! - [`objects`] — supporters vs regular objects, support assignment.
//! - [`relations`] — candidate pairs and the [`RelationLabeler`] hook.
//! - [`labels`] — the [`RoomLabeler`] hook and its data-driven default.
//! - [`model`] — the graph's data: rooms, doorways, objects with their supporters, relations.
//! - [`view`] — the graph on petgraph, with walks room → supporters → objects.
//!
//! [`build_scene_graph`] runs it all on a [`MapResult`].
//!
//! ```
//! use opg_core::mapping::MapResult;
//! use opg_core::scene_graph::{build_scene_graph, SceneGraphConfig, SceneGraphView};
//! // A 4 m × 3 m room: floor and walls sampled every 5 cm, one table, one cup on it.
//! let mut pts = Vec::new();
//! for i in 0..80 { for j in 0..60 {
//!     pts.push([i as f32 * 0.05, j as f32 * 0.05, 0.0]);
//! } }
//! for i in 0..80 { for z in [0.5f32, 1.0] {
//!     pts.extend([[i as f32 * 0.05, -0.05, z], [i as f32 * 0.05, 3.0, z]]);
//! } }
//! for j in 0..60 { for z in [0.5f32, 1.0] {
//!     pts.extend([[-0.05, j as f32 * 0.05, z], [4.0, j as f32 * 0.05, z]]);
//! } }
//! let map: MapResult = serde_json::from_value(serde_json::json!({
//!     "objects": [
//!         {"id": 0, "centroid": [2.0, 1.5, 0.4], "bbox_min": [1.5, 1.0, 0.0],
//!          "bbox_max": [2.5, 2.0, 0.75], "volume_m3": 0.75, "feature": [1.0],
//!          "label": "dining table", "caption": "a table", "point_count": 500,
//!          "detection_count": 9, "points": []},
//!         {"id": 1, "centroid": [2.0, 1.5, 0.8], "bbox_min": [1.95, 1.45, 0.75],
//!          "bbox_max": [2.05, 1.55, 0.85], "volume_m3": 0.001, "feature": [1.0],
//!          "label": "cup", "caption": "a cup", "point_count": 50,
//!          "detection_count": 4, "points": []}],
//!     "frames": [], "feature_dim": 1, "structure_points": pts,
//!     "stats": {"frames": 0, "segments_in": 0, "segments_rejected": 0,
//!               "nonfinite_points_dropped": 0, "points_out_of_range_dropped": 0,
//!               "merges": 0, "post_merges": 0, "dropped_few_detections": 0, "objects": 2}
//! })).unwrap();
//! let g = build_scene_graph(&map, &SceneGraphConfig::default())?;
//! assert_eq!(g.rooms.len(), 1);
//! let view = SceneGraphView::new(&g);
//! let table = &view.supporters_in(g.rooms[0].id)[0];
//! assert_eq!(view.supported_by(table.id)[0].0.label, "cup");
//! # Ok::<(), opg_core::scene_graph::SceneGraphError>(())
//! ```

pub mod config;
pub mod grid;
pub mod labels;
pub mod model;
pub mod objects;
pub mod occupancy;
pub mod relations;
pub mod rooms;
pub mod view;

pub use config::{ObjectConfig, RelationConfig, RoomConfig, SceneGraphConfig, SceneGraphError};
pub use grid::{Cell, DistanceField, GridSpec, OccupancyGrid, squared_edt};
pub use labels::{PriorRoomLabeler, RoomLabel, RoomLabeler, RoomPriors, RoomPriorsError};
pub use model::{
    Doorway, ObjectRole, Relation, RelationLabel, Room, SceneGraph, SceneObject, SupportKind,
};
pub use occupancy::{OccupancyConfig, OccupancyError, build_occupancy, estimate_floor_z};
pub use relations::{GeometricRelationLabeler, RelationLabeler};
pub use rooms::{RoomSegmentation, find_doorways, interior_mask, segment_rooms};
pub use view::{SceneEdge, SceneGraphView, SceneNode};

use crate::RoomId;
use crate::hooks::HookKind;
use crate::mapping::MapResult;

/// Builds the object scene graph of a map with the default labelers ([`PriorRoomLabeler`]
/// over the bundled table, [`GeometricRelationLabeler`] from `cfg.objects`).
///
/// See [`build_scene_graph_with`].
pub fn build_scene_graph(
    map: &MapResult,
    cfg: &SceneGraphConfig,
) -> Result<SceneGraph, SceneGraphError> {
    let rel = GeometricRelationLabeler::from_config(&cfg.objects);
    build_scene_graph_with(map, cfg, &PriorRoomLabeler::bundled(), &rel)
}

/// Builds the object scene graph `G_O` of a map (paper §III-B, design.md §4.2).
///
/// # Arguments
/// - `map`: the mapper's result — fused objects, structure points, per-frame poses (the
///   trajectory), all in the map (odometry) frame.
/// - `cfg`: every threshold.
/// - `room_labeler`: names each room from the objects in it.
/// - `relation_labeler`: labels each candidate object pair.
///
/// # Returns
/// Occupancy grid → interior and distance field → rooms by watershed ([`segment_rooms`]) →
/// doorways ([`find_doorways`]) → objects: room by majority of the room cells under the
/// footprint, role by volume, supporters ([`objects::assign_supporters`]) → room labels →
/// relations over candidate pairs. Deterministic: no map iteration order or thread count
/// reaches the output.
///
/// # Errors
/// A bad config, an object with a non-finite box or a feature of the wrong dimension, an
/// occupancy grid that cannot be built (no data, too large), or a labeler's failure
/// ([`SceneGraphError::Hook`], naming the room or the object pair): rooms are labelled in id
/// order, then pairs in [`relations::candidate_pairs`] order, and the first failure is
/// returned.
///
/// # Complexity
/// O(cells log cells + objects · supporters + candidate pairs).
pub fn build_scene_graph_with(
    map: &MapResult,
    cfg: &SceneGraphConfig,
    room_labeler: &dyn RoomLabeler,
    relation_labeler: &dyn RelationLabeler,
) -> Result<SceneGraph, SceneGraphError> {
    cfg.validate()?;
    for (index, o) in map.objects.iter().enumerate() {
        let bad = |reason: String| SceneGraphError::Object {
            index,
            id: o.id.0,
            reason,
        };
        if o.id.0 as usize != index {
            return Err(bad(format!("id must equal its position {index}")));
        }
        if !o
            .centroid
            .iter()
            .chain(&o.bbox_min)
            .chain(&o.bbox_max)
            .all(|v| v.is_finite())
            || !o.volume_m3.is_finite()
        {
            return Err(bad("centroid, box or volume is not finite".into()));
        }
        if (0..3).any(|k| o.bbox_min[k] > o.bbox_max[k]) {
            return Err(bad("bbox_min exceeds bbox_max".into()));
        }
        if o.feature.len() != map.feature_dim as usize {
            return Err(bad(format!(
                "feature has {} values, the map's dimension is {}",
                o.feature.len(),
                map.feature_dim
            )));
        }
    }
    let trajectory: Vec<[f64; 2]> = map
        .frames
        .iter()
        .map(|f| {
            [
                f.world_from_base.translation[0],
                f.world_from_base.translation[1],
            ]
        })
        .collect();
    let grid = build_occupancy(&map.structure_points, &trajectory, &cfg.occupancy)?;
    let seg = segment_rooms(&grid, &cfg.rooms);
    let spec = grid.spec;
    let mut sums = vec![([0.0f64; 2], 0usize); seg.rooms];
    for (i, r) in seg.room_of_cell.iter().enumerate() {
        if let Some(r) = r {
            let (ix, iy) = spec.coords(i);
            let c = spec.center_m(ix, iy);
            let s = &mut sums[r.0 as usize];
            s.0[0] += c[0];
            s.0[1] += c[1];
            s.1 += 1;
        }
    }
    let mut rooms: Vec<Room> = sums
        .iter()
        .enumerate()
        .map(|(k, (s, n))| Room {
            id: RoomId(k as u32),
            label: String::new(),
            label_score: 0.0,
            centroid_xy_m: [s[0] / (*n).max(1) as f64, s[1] / (*n).max(1) as f64],
            area_m2: *n as f64 * spec.resolution_m * spec.resolution_m,
        })
        .collect();
    let doorways: Vec<Doorway> = find_doorways(&grid, &seg, cfg.rooms.min_door_width_m)
        .into_iter()
        .map(|d| Doorway {
            rooms: d.rooms,
            center_xy_m: d.center_xy_m,
            width_m: d.width_m,
        })
        .collect();
    let mut objects: Vec<SceneObject> = map
        .objects
        .iter()
        .map(|o| SceneObject {
            id: o.id,
            label: o.label.clone(),
            caption: o.caption.clone(),
            centroid: o.centroid,
            bbox_min: o.bbox_min,
            bbox_max: o.bbox_max,
            volume_m3: o.volume_m3,
            feature: o.feature.clone(),
            point_count: o.point_count,
            detection_count: o.detection_count,
            role: ObjectRole::Regular,
            room: room_under(&spec, &seg.room_of_cell, o.bbox_min, o.bbox_max),
            supporters: Vec::new(),
        })
        .collect();
    let top_z_m: Vec<f64> = map
        .objects
        .iter()
        .map(|o| objects::top_surface_z_m(&o.points, o.bbox_max[2]))
        .collect();
    objects::assign_roles(&mut objects, &cfg.objects);
    objects::assign_supporters(&mut objects, &top_z_m, &cfg.objects);
    // A regular object outside every room takes its first supporter's room.
    for i in 0..objects.len() {
        if objects[i].room.is_none()
            && let Some(&(s, _)) = objects[i].supporters.first()
        {
            objects[i].room = objects[s.0 as usize].room;
        }
    }
    // Rooms in id order: the first labeler failure in that order stops the build.
    for room in &mut rooms {
        let inside: Vec<&SceneObject> =
            objects.iter().filter(|o| o.room == Some(room.id)).collect();
        let l = room_labeler
            .label_room(&inside)
            .map_err(|e| e.in_call(HookKind::RoomLabeler, format!("room {}", room.id)))?;
        room.label = l.label;
        room.label_score = if l.score.is_finite() {
            l.score.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    let relations = relations::label_relations(
        &objects,
        &top_z_m,
        cfg.relations.candidate_gap_m,
        relation_labeler,
    )?;
    Ok(SceneGraph {
        grid,
        room_of_cell: seg.room_of_cell,
        rooms,
        doorways,
        objects,
        relations,
        feature_dim: map.feature_dim,
    })
}

/// The room holding most cells under an object's footprint grown by 0.25 m (ties: lower id);
/// furniture stands on floor the sensors did not see, so the centre cell alone may be in no
/// room.
fn room_under(
    spec: &GridSpec,
    room_of_cell: &[Option<RoomId>],
    bbox_min: [f64; 3],
    bbox_max: [f64; 3],
) -> Option<RoomId> {
    const GROW_M: f64 = 0.25;
    let r = spec.resolution_m;
    let cell = |v: f64, o: f64, n: usize| -> usize {
        (((v - o) / r).floor().max(0.0) as usize).min(n.saturating_sub(1))
    };
    let (x0, x1) = (
        cell(bbox_min[0] - GROW_M, spec.origin_xy_m[0], spec.width),
        cell(bbox_max[0] + GROW_M, spec.origin_xy_m[0], spec.width),
    );
    let (y0, y1) = (
        cell(bbox_min[1] - GROW_M, spec.origin_xy_m[1], spec.height),
        cell(bbox_max[1] + GROW_M, spec.origin_xy_m[1], spec.height),
    );
    let mut tally = std::collections::BTreeMap::<RoomId, usize>::new();
    for iy in y0..=y1 {
        for ix in x0..=x1 {
            if let Some(Some(room)) = room_of_cell.get(spec.index(ix, iy)) {
                *tally.entry(*room).or_default() += 1;
            }
        }
    }
    tally
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(k, _)| k)
}
