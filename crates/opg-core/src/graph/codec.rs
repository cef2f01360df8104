//! The `.opg` payload, version 1: a hand-written little-endian layout (`docs/graph-format.md`
//! §2). Fixed-size records first, then the bulk `f32` feature matrices, then the texts, so that
//! loading is a few linear passes and Python can read the bulk arrays with `numpy.frombuffer`.
//! Every count is checked against the bytes left before anything is allocated.

use super::{GraphError, GraphMeta, InvalidGraph, ObjectPathGraph};
use crate::container::{DecodeError, PayloadReader, Record};
use crate::observation::Keypoint;
use crate::path_graph::{NavEdge, NavNode, NavNodeKind, PathGraph};
use crate::scene_graph::{
    Cell, Doorway, GridSpec, ObjectRole, OccupancyGrid, Relation, RelationLabel, Room, SceneGraph,
    SceneObject, SupportKind,
};
use crate::{NavNodeId, ObjectId, RoomId};

/// `u32` standing for "none" in optional id fields.
pub(crate) const NONE: u32 = u32::MAX;
/// Bytes of the grid header (origin, resolution, width, height).
pub(crate) const GRID_HEADER_LEN: usize = 32;
/// Bytes of a room record.
pub(crate) const ROOM_RECORD_LEN: usize = 32;
/// Bytes of a doorway record.
pub(crate) const DOORWAY_RECORD_LEN: usize = 32;
/// Bytes of an object record.
pub(crate) const OBJECT_RECORD_LEN: usize = 108;
/// Bytes of a supporter entry.
pub(crate) const SUPPORTER_LEN: usize = 5;
/// Bytes of a relation record.
pub(crate) const RELATION_RECORD_LEN: usize = 13;
/// Bytes of a nav node record.
pub(crate) const NODE_RECORD_LEN: usize = 32;
/// Bytes of a keypoint record.
pub(crate) const KEYPOINT_RECORD_LEN: usize = 25;
/// Bytes of an edge record.
pub(crate) const EDGE_RECORD_LEN: usize = 16;

fn count_u32(what: impl Fn() -> String, len: usize) -> Result<u32, InvalidGraph> {
    // u32::MAX is the "none" sentinel, so the largest id must stay below it.
    match u32::try_from(len) {
        Ok(n) if n < NONE => Ok(n),
        _ => Err(InvalidGraph::TooMany { what: what(), len }),
    }
}

fn opt_id(id: Option<u32>) -> u32 {
    id.unwrap_or(NONE)
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, vs: &[f64]) {
        for v in vs {
            self.f64(*v);
        }
    }
    fn f32s(&mut self, vs: &[f32]) {
        for v in vs {
            self.f32(*v);
        }
    }
    fn str(&mut self, what: impl Fn() -> String, s: &str) -> Result<(), InvalidGraph> {
        let n = count_u32(what, s.len())?;
        self.u32(n);
        self.0.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

pub(crate) fn cell_code(c: Cell) -> u8 {
    c as u8
}

fn role_code(r: ObjectRole) -> u8 {
    match r {
        ObjectRole::Supporter => 0,
        ObjectRole::Regular => 1,
    }
}

fn support_code(k: SupportKind) -> u8 {
    match k {
        SupportKind::On => 0,
        SupportKind::Inside => 1,
        SupportKind::NextTo => 2,
        SupportKind::Nearest => 3,
    }
}

fn relation_code(l: RelationLabel) -> u8 {
    match l {
        RelationLabel::OnTopOf => 0,
        RelationLabel::Inside => 1,
        RelationLabel::Under => 2,
        RelationLabel::NextTo => 3,
    }
}

fn kind_code(k: NavNodeKind) -> u8 {
    match k {
        NavNodeKind::Trajectory => 0,
        NavNodeKind::Doorway => 1,
        NavNodeKind::FreeSpace => 2,
        NavNodeKind::Bridge => 3,
        NavNodeKind::Approach => 4,
    }
}

/// Encodes a graph that has passed [`ObjectPathGraph::validate`].
pub(crate) fn encode(g: &ObjectPathGraph) -> Result<Vec<u8>, InvalidGraph> {
    let s = &g.scene;
    let p = &g.path;
    let dim = s.feature_dim as usize;
    let n_kp: usize = p.nodes.iter().map(|n| n.snapshot.len()).sum();
    let n_sup: usize = s.objects.iter().map(|o| o.supporters.len()).sum();
    let texts: usize = s
        .objects
        .iter()
        .map(|o| 8 + o.label.len() + o.caption.len())
        .chain(s.rooms.iter().map(|r| 4 + r.label.len()))
        .chain(
            p.nodes
                .iter()
                .flat_map(|n| &n.snapshot)
                .map(|k| 4 + k.label.len()),
        )
        .sum();
    let capacity = 12
        + g.meta.source.len()
        + g.meta.mapper_config_json.len()
        + g.meta.build_config_json.len()
        + 4
        + GRID_HEADER_LEN
        + s.grid.cells.len() * 5
        + 24
        + s.rooms.len() * ROOM_RECORD_LEN
        + s.doorways.len() * DOORWAY_RECORD_LEN
        + s.objects.len() * (OBJECT_RECORD_LEN + 4 * dim + 4)
        + n_sup * SUPPORTER_LEN
        + s.relations.len() * RELATION_RECORD_LEN
        + p.nodes.len() * NODE_RECORD_LEN
        + n_kp * (KEYPOINT_RECORD_LEN + 4 * dim)
        + p.edges.len() * EDGE_RECORD_LEN
        + texts;
    let mut w = Writer(Vec::with_capacity(capacity));
    let GraphMeta {
        source,
        mapper_config_json,
        build_config_json,
    } = &g.meta;
    w.str(|| "meta.source".into(), source)?;
    w.str(|| "meta.mapper_config_json".into(), mapper_config_json)?;
    w.str(|| "meta.build_config_json".into(), build_config_json)?;
    w.u32(s.feature_dim);

    let GridSpec {
        origin_xy_m,
        resolution_m,
        width,
        height,
    } = s.grid.spec;
    w.f64s(&origin_xy_m);
    w.f64(resolution_m);
    w.u32(count_u32(|| "grid width".into(), width)?);
    w.u32(count_u32(|| "grid height".into(), height)?);
    w.0.extend(s.grid.cells.iter().map(|&c| cell_code(c)));
    for r in &s.room_of_cell {
        w.u32(opt_id(r.map(|r| r.0)));
    }

    w.u32(count_u32(|| "rooms".into(), s.rooms.len())?);
    w.u32(count_u32(|| "doorways".into(), s.doorways.len())?);
    w.u32(count_u32(|| "objects".into(), s.objects.len())?);
    w.u32(count_u32(|| "relations".into(), s.relations.len())?);
    w.u32(count_u32(|| "nav nodes".into(), p.nodes.len())?);
    w.u32(count_u32(|| "edges".into(), p.edges.len())?);

    for r in &s.rooms {
        // Destructured so that a new field fails to compile here rather than being dropped.
        let Room {
            id,
            label: _,
            label_score,
            centroid_xy_m,
            area_m2,
        } = r;
        w.u32(id.0);
        w.f32(*label_score);
        w.f64s(centroid_xy_m);
        w.f64(*area_m2);
    }
    for r in &s.rooms {
        w.str(|| format!("room {} label", r.id), &r.label)?;
    }
    for d in &s.doorways {
        let Doorway {
            rooms,
            center_xy_m,
            width_m,
        } = d;
        w.u32(rooms[0].0);
        w.u32(rooms[1].0);
        w.f64s(center_xy_m);
        w.f64(*width_m);
    }
    for o in &s.objects {
        let SceneObject {
            id,
            label: _,
            caption: _,
            centroid,
            bbox_min,
            bbox_max,
            volume_m3,
            feature: _,
            point_count,
            detection_count,
            role,
            room,
            supporters,
        } = o;
        w.u32(id.0);
        w.f64s(centroid);
        w.f64s(bbox_min);
        w.f64s(bbox_max);
        w.f64(*volume_m3);
        w.u64(*point_count);
        w.u32(*detection_count);
        w.u32(opt_id(room.map(|r| r.0)));
        w.u8(role_code(*role));
        w.0.extend_from_slice(&[0; 3]);
        w.u32(count_u32(
            || format!("object {id} supporters"),
            supporters.len(),
        )?);
    }
    for o in &s.objects {
        w.f32s(&o.feature);
    }
    for o in &s.objects {
        for &(sup, kind) in &o.supporters {
            w.u32(sup.0);
            w.u8(support_code(kind));
        }
    }
    for o in &s.objects {
        w.str(|| format!("object {} label", o.id), &o.label)?;
        w.str(|| format!("object {} caption", o.id), &o.caption)?;
    }
    for r in &s.relations {
        let Relation {
            subject,
            object,
            label,
            confidence,
        } = r;
        w.u32(subject.0);
        w.u32(object.0);
        w.u8(relation_code(*label));
        w.f32(*confidence);
    }
    for n in &p.nodes {
        let NavNode {
            id,
            kind,
            position_xy_m,
            room,
            snapshot,
        } = n;
        w.u32(id.0);
        w.u8(kind_code(*kind));
        w.0.extend_from_slice(&[0; 3]);
        w.f64s(position_xy_m);
        w.u32(opt_id(room.map(|r| r.0)));
        w.u32(count_u32(
            || format!("nav node {id} snapshot"),
            snapshot.len(),
        )?);
    }
    // A snapshot keypoint usually carries its object's fused feature: stored once, by
    // reference (flag bit 1), when the bits are identical.
    let shares = |k: &Keypoint| {
        k.object
            .and_then(|o| s.objects.get(o.index()))
            .is_some_and(|o| {
                o.feature.len() == k.feature.len()
                    && o.feature
                        .iter()
                        .zip(&k.feature)
                        .all(|(a, b)| a.to_bits() == b.to_bits())
            })
    };
    for k in p.nodes.iter().flat_map(|n| &n.snapshot) {
        let Keypoint {
            bearing_rad,
            range_m,
            label: _,
            feature: _,
            confidence,
            object,
        } = k;
        w.f64(*bearing_rad);
        w.f64(range_m.unwrap_or(0.0));
        w.f32(*confidence);
        w.u32(opt_id(object.map(|o| o.0)));
        w.u8(u8::from(range_m.is_some()) | (u8::from(shares(k)) << 1));
    }
    for k in p.nodes.iter().flat_map(|n| &n.snapshot) {
        if shares(k) {
            continue;
        }
        if k.feature.len() != dim {
            // validate() checks this; kept so that the bulk section can never be misaligned.
            return Err(InvalidGraph::Length {
                what: "snapshot keypoint feature",
                len: k.feature.len(),
                expected: dim,
            });
        }
        w.f32s(&k.feature);
    }
    for n in &p.nodes {
        for (i, k) in n.snapshot.iter().enumerate() {
            w.str(
                || format!("nav node {} snapshot[{i}] label", n.id),
                &k.label,
            )?;
        }
    }
    for e in &p.edges {
        let NavEdge { a, b, length_m } = e;
        w.u32(a.0);
        w.u32(b.0);
        w.f64(*length_m);
    }
    for goal in &p.object_goals {
        w.u32(opt_id(goal.map(|n| n.0)));
    }
    Ok(w.0)
}

fn opt<T>(v: u32, f: impl Fn(u32) -> T) -> Option<T> {
    (v != NONE).then(|| f(v))
}

/// Decodes a payload of version 1 (not yet validated).
pub(crate) fn decode(payload: &[u8]) -> Result<ObjectPathGraph, GraphError> {
    let mut r = PayloadReader::new(payload);
    let source = r.string("meta.source")?;
    let mapper_config_json = r.string("meta.mapper_config_json")?;
    let build_config_json = r.string("meta.build_config_json")?;
    let feature_dim = r.u32("feature_dim")?;
    let dim = feature_dim as usize;

    let gh = Record(r.take_n(1, GRID_HEADER_LEN, "grid header")?);
    let (width, height) = (gh.u32(24) as usize, gh.u32(28) as usize);
    let n_cells = (width as u64) * (height as u64);
    if n_cells > super::MAX_GRID_CELLS {
        return Err(GraphError::from(DecodeError::at(
            r.pos() - 8,
            format!(
                "grid of {width} × {height} cells is over the limit of {}",
                super::MAX_GRID_CELLS
            ),
        )));
    }
    let n_cells = n_cells as usize;
    let spec = GridSpec {
        origin_xy_m: gh.f64x2(0),
        resolution_m: gh.f64(16),
        width,
        height,
    };
    let at = r.pos();
    let raw = r.take_n(n_cells, 1, "grid cells")?;
    if let Some(i) = raw.iter().position(|&b| b > 2) {
        return Err(GraphError::from(DecodeError::at(
            at + i,
            format!(
                "grid cell {i} has code {}; codes are 0 unknown, 1 free, 2 occupied",
                raw[i]
            ),
        )));
    }
    // Checked above: one branch-free pass.
    const CELLS: [Cell; 3] = [Cell::Unknown, Cell::Free, Cell::Occupied];
    let cells: Vec<Cell> = raw.iter().map(|&b| CELLS[usize::from(b.min(2))]).collect();
    let raw = r.take_n(n_cells, 4, "room_of_cell")?;
    let (raw, _) = raw.as_chunks::<4>();
    let room_of_cell: Vec<Option<RoomId>> = raw
        .iter()
        .map(|b| opt(u32::from_le_bytes(*b), RoomId))
        .collect();

    let n_rooms = r.u32("room count")? as usize;
    let n_doorways = r.u32("doorway count")? as usize;
    let n_objects = r.u32("object count")? as usize;
    let n_relations = r.u32("relation count")? as usize;
    let n_nodes = r.u32("nav node count")? as usize;
    let n_edges = r.u32("edge count")? as usize;

    let raw = r.take_n(n_rooms, ROOM_RECORD_LEN, "room records")?;
    let mut rooms: Vec<Room> = raw
        .chunks_exact(ROOM_RECORD_LEN)
        .map(|c| {
            let c = Record(c);
            Room {
                id: RoomId(c.u32(0)),
                label: String::new(),
                label_score: c.f32(4),
                centroid_xy_m: c.f64x2(8),
                area_m2: c.f64(24),
            }
        })
        .collect();
    for (i, room) in rooms.iter_mut().enumerate() {
        room.label = r.string(&format!("room at position {i}: label"))?;
    }
    let raw = r.take_n(n_doorways, DOORWAY_RECORD_LEN, "doorway records")?;
    let doorways: Vec<Doorway> = raw
        .chunks_exact(DOORWAY_RECORD_LEN)
        .map(|c| {
            let c = Record(c);
            Doorway {
                rooms: [RoomId(c.u32(0)), RoomId(c.u32(4))],
                center_xy_m: c.f64x2(8),
                width_m: c.f64(24),
            }
        })
        .collect();

    let at = r.pos();
    let raw = r.take_n(n_objects, OBJECT_RECORD_LEN, "object records")?;
    let mut objects = Vec::with_capacity(n_objects);
    let mut n_supporters_of = Vec::with_capacity(n_objects);
    for (i, c) in raw.chunks_exact(OBJECT_RECORD_LEN).enumerate() {
        let c = Record(c);
        let rec_at = at + i * OBJECT_RECORD_LEN;
        let role = match c.0[100] {
            0 => ObjectRole::Supporter,
            1 => ObjectRole::Regular,
            other => {
                return Err(GraphError::from(DecodeError::at(
                    rec_at + 100,
                    format!(
                        "object at position {i}: role code {other}; codes are 0 supporter, 1 regular"
                    ),
                )));
            }
        };
        if c.0[101..104] != [0, 0, 0] {
            return Err(GraphError::from(DecodeError::at(
                rec_at + 101,
                format!("object at position {i}: reserved bytes are not 0"),
            )));
        }
        n_supporters_of.push(c.u32(104) as usize);
        objects.push(SceneObject {
            id: ObjectId(c.u32(0)),
            label: String::new(),
            caption: String::new(),
            centroid: c.f64x3(4),
            bbox_min: c.f64x3(28),
            bbox_max: c.f64x3(52),
            volume_m3: c.f64(76),
            feature: Vec::new(),
            point_count: c.u64(84),
            detection_count: c.u32(92),
            role,
            room: opt(c.u32(96), RoomId),
            supporters: Vec::new(),
        });
    }
    let features = r.f32_rows(n_objects, dim, "object features")?;
    for (o, f) in objects.iter_mut().zip(features) {
        o.feature = f;
    }
    // A sum of u32 counts fits in u64; checked against the bytes left before any allocation.
    let total: u64 = n_supporters_of.iter().map(|&n| n as u64).sum();
    let at = r.pos();
    let raw = r.take_n(
        usize::try_from(total).unwrap_or(usize::MAX),
        SUPPORTER_LEN,
        "supporters",
    )?;
    let mut entries = raw.chunks_exact(SUPPORTER_LEN).enumerate();
    for (o, &n) in objects.iter_mut().zip(&n_supporters_of) {
        o.supporters.reserve_exact(n);
        for (j, e) in entries.by_ref().take(n) {
            let kind = match e[4] {
                0 => SupportKind::On,
                1 => SupportKind::Inside,
                2 => SupportKind::NextTo,
                3 => SupportKind::Nearest,
                other => {
                    return Err(GraphError::from(DecodeError::at(
                        at + j * SUPPORTER_LEN + 4,
                        format!(
                            "object {}: support kind code {other}; codes are 0 on, 1 inside, 2 next_to, 3 nearest",
                            o.id
                        ),
                    )));
                }
            };
            o.supporters.push((ObjectId(Record(e).u32(0)), kind));
        }
    }
    for (i, o) in objects.iter_mut().enumerate() {
        o.label = r.string(&format!("object at position {i}: label"))?;
        o.caption = r.string(&format!("object at position {i}: caption"))?;
    }

    let at = r.pos();
    let raw = r.take_n(n_relations, RELATION_RECORD_LEN, "relation records")?;
    let mut relations = Vec::with_capacity(n_relations);
    for (i, c) in raw.chunks_exact(RELATION_RECORD_LEN).enumerate() {
        let c = Record(c);
        let label = match c.0[8] {
            0 => RelationLabel::OnTopOf,
            1 => RelationLabel::Inside,
            2 => RelationLabel::Under,
            3 => RelationLabel::NextTo,
            other => {
                return Err(GraphError::from(DecodeError::at(
                    at + i * RELATION_RECORD_LEN + 8,
                    format!(
                        "relation at position {i}: label code {other}; codes are 0 on_top_of, 1 inside, 2 under, 3 next_to"
                    ),
                )));
            }
        };
        relations.push(Relation {
            subject: ObjectId(c.u32(0)),
            object: ObjectId(c.u32(4)),
            label,
            confidence: c.f32(9),
        });
    }

    let at = r.pos();
    let raw = r.take_n(n_nodes, NODE_RECORD_LEN, "nav node records")?;
    let mut nodes = Vec::with_capacity(n_nodes);
    let mut n_kp_of = Vec::with_capacity(n_nodes);
    for (i, c) in raw.chunks_exact(NODE_RECORD_LEN).enumerate() {
        let c = Record(c);
        let rec_at = at + i * NODE_RECORD_LEN;
        let kind = match c.0[4] {
            0 => NavNodeKind::Trajectory,
            1 => NavNodeKind::Doorway,
            2 => NavNodeKind::FreeSpace,
            3 => NavNodeKind::Bridge,
            4 => NavNodeKind::Approach,
            other => {
                return Err(GraphError::from(DecodeError::at(
                    rec_at + 4,
                    format!(
                        "nav node at position {i}: kind code {other}; codes are 0 trajectory, 1 doorway, 2 free_space, 3 bridge, 4 approach"
                    ),
                )));
            }
        };
        if c.0[5..8] != [0, 0, 0] {
            return Err(GraphError::from(DecodeError::at(
                rec_at + 5,
                format!("nav node at position {i}: reserved bytes are not 0"),
            )));
        }
        n_kp_of.push(c.u32(28) as usize);
        nodes.push(NavNode {
            id: NavNodeId(c.u32(0)),
            kind,
            position_xy_m: c.f64x2(8),
            room: opt(c.u32(24), RoomId),
            snapshot: Vec::new(),
        });
    }
    let total_kp: u64 = n_kp_of.iter().map(|&n| n as u64).sum();
    let total_kp = usize::try_from(total_kp).unwrap_or(usize::MAX);
    let at = r.pos();
    let raw = r.take_n(total_kp, KEYPOINT_RECORD_LEN, "snapshot keypoint records")?;
    let mut keypoints = Vec::with_capacity(total_kp);
    let mut shared = Vec::with_capacity(total_kp);
    for (i, c) in raw.chunks_exact(KEYPOINT_RECORD_LEN).enumerate() {
        let c = Record(c);
        let flags = c.0[24];
        let range_bits = c.u64(8);
        let object = opt(c.u32(20), ObjectId);
        let flag_at = at + i * KEYPOINT_RECORD_LEN + 24;
        if flags > 3 || (flags & 1 == 0 && range_bits != 0) {
            return Err(GraphError::from(DecodeError::at(
                flag_at,
                format!(
                    "snapshot keypoint {i}: flags {flags:#04x} with range bits {range_bits:#x}; bit 0 = has a range (else the range field is 0), bit 1 = shares its object's feature, no other bits"
                ),
            )));
        }
        let shares = flags & 2 != 0;
        if shares && object.is_none_or(|o| o.index() >= objects.len()) {
            return Err(GraphError::from(DecodeError::at(
                flag_at,
                format!(
                    "snapshot keypoint {i}: shares the feature of object {}, which does not exist (the graph has {} objects)",
                    object.map_or("none".to_string(), |o| o.to_string()),
                    objects.len()
                ),
            )));
        }
        shared.push(shares);
        keypoints.push(Keypoint {
            bearing_rad: c.f64(0),
            range_m: (flags & 1 == 1).then(|| f64::from_bits(range_bits)),
            label: String::new(),
            feature: Vec::new(),
            confidence: c.f32(16),
            object,
        });
    }
    let own = shared.iter().filter(|&&s| !s).count();
    let mut features = r
        .f32_rows(own, dim, "snapshot keypoint features")?
        .into_iter();
    for (k, &shares) in keypoints.iter_mut().zip(&shared) {
        k.feature = match (shares, k.object) {
            (true, Some(o)) => objects[o.index()].feature.clone(),
            _ => features.next().unwrap_or_default(),
        };
    }
    for (i, k) in keypoints.iter_mut().enumerate() {
        k.label = r.string(&format!("snapshot keypoint {i}: label"))?;
    }
    let mut keypoints = keypoints.into_iter();
    for (n, &count) in nodes.iter_mut().zip(&n_kp_of) {
        n.snapshot = keypoints.by_ref().take(count).collect();
    }

    let raw = r.take_n(n_edges, EDGE_RECORD_LEN, "edge records")?;
    let edges: Vec<NavEdge> = raw
        .chunks_exact(EDGE_RECORD_LEN)
        .map(|c| {
            let c = Record(c);
            NavEdge {
                a: NavNodeId(c.u32(0)),
                b: NavNodeId(c.u32(4)),
                length_m: c.f64(8),
            }
        })
        .collect();
    let raw = r.take_n(n_objects, 4, "object goals")?;
    let (raw, _) = raw.as_chunks::<4>();
    let object_goals = raw
        .iter()
        .map(|b| opt(u32::from_le_bytes(*b), NavNodeId))
        .collect();
    if r.left() != 0 {
        return Err(GraphError::from(r.err(format!(
            "{} bytes after the object goals; the payload should end here",
            r.left()
        ))));
    }
    Ok(ObjectPathGraph {
        meta: GraphMeta {
            source,
            mapper_config_json,
            build_config_json,
        },
        scene: SceneGraph {
            grid: OccupancyGrid { spec, cells },
            room_of_cell,
            rooms,
            doorways,
            objects,
            relations,
            feature_dim,
        },
        path: PathGraph {
            nodes,
            edges,
            object_goals,
        },
    })
}
