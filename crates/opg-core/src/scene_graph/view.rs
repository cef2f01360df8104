//! The scene graph on petgraph (`G_O = (V_room ∪ V_obj, E_O)`, paper §III-D.1): room and
//! object nodes; `contains` (room → supporter, room → orphan), `supports` (supporter →
//! regular object), `relation` (subject → object) and `door` (room → room, both ways) edges.

use super::model::{Doorway, Relation, SceneGraph, SceneObject, SupportKind};
use crate::{ObjectId, RoomId};
use petgraph::Direction;
use petgraph::graph::{DiGraph, NodeIndex};
use petgraph::visit::EdgeRef;

/// A node of the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SceneNode {
    /// A room.
    Room(RoomId),
    /// An object (supporter or regular).
    Object(ObjectId),
}

/// An edge of the view; indices point into the [`SceneGraph`]'s vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SceneEdge {
    /// Room → supporter, or room → regular object with no supporter.
    Contains,
    /// Supporter → regular object, with how it rests there.
    Supports(SupportKind),
    /// Subject → object; index into [`SceneGraph::relations`].
    Relation(usize),
    /// Room → room through a doorway; index into [`SceneGraph::doorways`].
    Door(usize),
}

/// A petgraph view of a [`SceneGraph`], borrowed from it.
#[derive(Clone, Debug)]
pub struct SceneGraphView<'a> {
    /// The data.
    pub data: &'a SceneGraph,
    /// The graph.
    pub graph: DiGraph<SceneNode, SceneEdge>,
    room_nodes: Vec<NodeIndex>,
    object_nodes: Vec<NodeIndex>,
}

impl<'a> SceneGraphView<'a> {
    /// Builds the view. Ids out of range (a hand-edited graph) are skipped, not trusted.
    ///
    /// # Complexity
    /// O(rooms + objects + relations + doorways).
    pub fn new(data: &'a SceneGraph) -> SceneGraphView<'a> {
        let mut graph = DiGraph::new();
        let room_nodes: Vec<NodeIndex> = data
            .rooms
            .iter()
            .map(|r| graph.add_node(SceneNode::Room(r.id)))
            .collect();
        let object_nodes: Vec<NodeIndex> = data
            .objects
            .iter()
            .map(|o| graph.add_node(SceneNode::Object(o.id)))
            .collect();
        let room = |id: RoomId| room_nodes.get(id.0 as usize).copied();
        let object = |id: ObjectId| object_nodes.get(id.0 as usize).copied();
        for (i, o) in data.objects.iter().enumerate() {
            let me = object_nodes[i];
            let mut attached = false;
            for &(s, kind) in &o.supporters {
                if let Some(sn) = object(s) {
                    graph.add_edge(sn, me, SceneEdge::Supports(kind));
                    attached = true;
                }
            }
            if !attached && let Some(rn) = o.room.and_then(room) {
                graph.add_edge(rn, me, SceneEdge::Contains);
            }
        }
        for (k, r) in data.relations.iter().enumerate() {
            if let (Some(a), Some(b)) = (object(r.subject), object(r.object)) {
                graph.add_edge(a, b, SceneEdge::Relation(k));
            }
        }
        for (k, d) in data.doorways.iter().enumerate() {
            if let (Some(a), Some(b)) = (room(d.rooms[0]), room(d.rooms[1])) {
                graph.add_edge(a, b, SceneEdge::Door(k));
                graph.add_edge(b, a, SceneEdge::Door(k));
            }
        }
        SceneGraphView {
            data,
            graph,
            room_nodes,
            object_nodes,
        }
    }

    /// The node of a room.
    pub fn room_node(&self, id: RoomId) -> Option<NodeIndex> {
        self.room_nodes.get(id.0 as usize).copied()
    }

    /// The node of an object.
    pub fn object_node(&self, id: ObjectId) -> Option<NodeIndex> {
        self.object_nodes.get(id.0 as usize).copied()
    }

    fn object_of(&self, n: NodeIndex) -> Option<&'a SceneObject> {
        match self.graph[n] {
            SceneNode::Object(id) => self.data.objects.get(id.0 as usize),
            SceneNode::Room(_) => None,
        }
    }

    /// What a room contains directly: its supporters and its orphans without a supporter,
    /// by id.
    pub fn room_children(&self, room: RoomId) -> Vec<&'a SceneObject> {
        let Some(n) = self.room_node(room) else {
            return Vec::new();
        };
        let mut v: Vec<&SceneObject> = self
            .graph
            .edges_directed(n, Direction::Outgoing)
            .filter(|e| matches!(e.weight(), SceneEdge::Contains))
            .filter_map(|e| self.object_of(e.target()))
            .collect();
        v.sort_by_key(|o| o.id);
        v
    }

    /// The supporters of a room, by id.
    pub fn supporters_in(&self, room: RoomId) -> Vec<&'a SceneObject> {
        self.room_children(room)
            .into_iter()
            .filter(|o| o.role == super::ObjectRole::Supporter)
            .collect()
    }

    /// The objects a supporter carries, with how, by id.
    pub fn supported_by(&self, supporter: ObjectId) -> Vec<(&'a SceneObject, SupportKind)> {
        let Some(n) = self.object_node(supporter) else {
            return Vec::new();
        };
        let mut v: Vec<(&SceneObject, SupportKind)> = self
            .graph
            .edges_directed(n, Direction::Outgoing)
            .filter_map(|e| match *e.weight() {
                SceneEdge::Supports(k) => self.object_of(e.target()).map(|o| (o, k)),
                _ => None,
            })
            .collect();
        v.sort_by_key(|x| x.0.id);
        v
    }

    /// Every object of a room: its children and what its supporters carry, by id.
    pub fn objects_in(&self, room: RoomId) -> Vec<&'a SceneObject> {
        let mut v = Vec::new();
        for o in self.room_children(room) {
            v.push(o);
            v.extend(self.supported_by(o.id).into_iter().map(|x| x.0));
        }
        v.sort_by_key(|o| o.id);
        v.dedup_by_key(|o| o.id);
        v
    }

    /// The relations an object takes part in, as subject or object, in the order of
    /// [`SceneGraph::relations`].
    pub fn relations_of(&self, object: ObjectId) -> Vec<&'a Relation> {
        let Some(n) = self.object_node(object) else {
            return Vec::new();
        };
        let mut idx: Vec<usize> = self
            .graph
            .edges_directed(n, Direction::Outgoing)
            .chain(self.graph.edges_directed(n, Direction::Incoming))
            .filter_map(|e| match *e.weight() {
                SceneEdge::Relation(k) => Some(k),
                _ => None,
            })
            .collect();
        idx.sort_unstable();
        idx.dedup();
        idx.into_iter().map(|k| &self.data.relations[k]).collect()
    }

    /// The doorways of a room, in the order of [`SceneGraph::doorways`].
    pub fn doors_of(&self, room: RoomId) -> Vec<&'a Doorway> {
        let Some(n) = self.room_node(room) else {
            return Vec::new();
        };
        let mut idx: Vec<usize> = self
            .graph
            .edges_directed(n, Direction::Outgoing)
            .filter_map(|e| match *e.weight() {
                SceneEdge::Door(k) => Some(k),
                _ => None,
            })
            .collect();
        idx.sort_unstable();
        idx.into_iter().map(|k| &self.data.doorways[k]).collect()
    }

    /// The rooms a room shares a doorway with, ascending.
    pub fn neighbours(&self, room: RoomId) -> Vec<RoomId> {
        let mut v: Vec<RoomId> = self
            .doors_of(room)
            .into_iter()
            .map(|d| {
                if d.rooms[0] == room {
                    d.rooms[1]
                } else {
                    d.rooms[0]
                }
            })
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The room an object hangs off: its own, else the first supporter's.
    pub fn room_of(&self, object: ObjectId) -> Option<RoomId> {
        let o = self.data.objects.get(object.0 as usize)?;
        o.room.or_else(|| {
            o.supporters
                .first()
                .and_then(|&(s, _)| self.data.objects.get(s.0 as usize))
                .and_then(|s| s.room)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene_graph::grid::{GridSpec, OccupancyGrid};
    use crate::scene_graph::model::{ObjectRole, RelationLabel, Room};
    use crate::scene_graph::objects::tests::obj;

    fn two_rooms_a_door_a_table_and_a_cup() -> SceneGraph {
        let spec = GridSpec {
            origin_xy_m: [0.0, 0.0],
            resolution_m: 1.0,
            width: 2,
            height: 1,
        };
        let room = |id: u32, label: &str| Room {
            id: RoomId(id),
            label: label.into(),
            label_score: 0.9,
            centroid_xy_m: [id as f64 + 0.5, 0.5],
            area_m2: 1.0,
        };
        let mut table = obj(0, "table", [0.1, 0.1, 0.0], [0.9, 0.9, 0.75]);
        table.role = ObjectRole::Supporter;
        table.room = Some(RoomId(0));
        let mut cup = obj(1, "cup", [0.4, 0.4, 0.75], [0.5, 0.5, 0.85]);
        cup.room = Some(RoomId(0));
        cup.supporters = vec![(ObjectId(0), SupportKind::On)];
        let mut book = obj(2, "book", [1.4, 0.4, 0.0], [1.6, 0.6, 0.05]);
        book.room = Some(RoomId(1));
        SceneGraph {
            grid: OccupancyGrid::unknown(spec),
            room_of_cell: vec![Some(RoomId(0)), Some(RoomId(1))],
            rooms: vec![room(0, "kitchen"), room(1, "hall")],
            doorways: vec![Doorway {
                rooms: [RoomId(0), RoomId(1)],
                center_xy_m: [1.0, 0.5],
                width_m: 0.9,
            }],
            objects: vec![table, cup, book],
            relations: vec![Relation {
                subject: ObjectId(1),
                object: ObjectId(0),
                label: RelationLabel::OnTopOf,
                confidence: 0.9,
            }],
            feature_dim: 1,
        }
    }

    #[test]
    fn walks_rooms_supporters_objects_relations_and_doors() {
        let g = two_rooms_a_door_a_table_and_a_cup();
        let v = SceneGraphView::new(&g);
        assert_eq!(v.graph.node_count(), 5);
        let sup: Vec<u32> = v.supporters_in(RoomId(0)).iter().map(|o| o.id.0).collect();
        assert_eq!(sup, [0]);
        let carried: Vec<(u32, SupportKind)> = v
            .supported_by(ObjectId(0))
            .iter()
            .map(|(o, k)| (o.id.0, *k))
            .collect();
        assert_eq!(carried, [(1, SupportKind::On)]);
        let in_0: Vec<u32> = v.objects_in(RoomId(0)).iter().map(|o| o.id.0).collect();
        assert_eq!(in_0, [0, 1]);
        // The book has no supporter: the room holds it directly.
        let kids: Vec<u32> = v.room_children(RoomId(1)).iter().map(|o| o.id.0).collect();
        assert_eq!(kids, [2]);
        assert!(v.supporters_in(RoomId(1)).is_empty());
        let rel = v.relations_of(ObjectId(0));
        assert_eq!(rel.len(), 1);
        assert_eq!(rel[0].label.phrase(), "on top of");
        assert_eq!(v.relations_of(ObjectId(1)).len(), 1);
        assert!(v.relations_of(ObjectId(2)).is_empty());
        assert_eq!(v.doors_of(RoomId(1)).len(), 1);
        assert_eq!(v.neighbours(RoomId(0)), [RoomId(1)]);
        assert_eq!(v.neighbours(RoomId(1)), [RoomId(0)]);
        assert_eq!(v.room_of(ObjectId(1)), Some(RoomId(0)));
        // Out-of-range ids ask for nothing and break nothing.
        assert!(v.supported_by(ObjectId(99)).is_empty());
        assert!(v.neighbours(RoomId(7)).is_empty());
    }

    #[test]
    fn dangling_ids_are_skipped() {
        let mut g = two_rooms_a_door_a_table_and_a_cup();
        g.objects[1]
            .supporters
            .push((ObjectId(42), SupportKind::NextTo));
        g.doorways[0].rooms[1] = RoomId(9);
        let v = SceneGraphView::new(&g);
        assert!(v.neighbours(RoomId(0)).is_empty());
        assert_eq!(v.supported_by(ObjectId(0)).len(), 1);
    }
}
