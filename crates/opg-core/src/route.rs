//! Routing over the navigation graph `G_P` (paper §III-D.3, design.md §4.5): the shortest route
//! from the localised node to the goal node, by Dijkstra or A* with a Euclidean heuristic
//! (petgraph), to a node or to an object's goal node; the start node of an arbitrary position
//! (the nearest node in line of sight on the occupancy grid); connected components, so that a
//! route between components is an error that says so instead of a silent "no path".
//!
//! Build a [`Router`] once per graph (O(nodes + edges)) and ask it many routes.

use crate::path_graph::PathGraph;
use crate::path_graph::{Components, connected_components};
use crate::scene_graph::{Cell, OccupancyGrid};
use crate::{NavNodeId, ObjectId};
use petgraph::graph::{NodeIndex, UnGraph};
use petgraph::visit::EdgeRef;
use serde::Serialize;

/// Which search to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Dijkstra (A* with a zero heuristic).
    Dijkstra,
    /// A* with the straight-line distance to the goal as the heuristic.
    AStar,
}

/// A route: the nodes from start to goal (both included) and its length.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Route {
    /// Node sequence, start first.
    pub nodes: Vec<NavNodeId>,
    /// Sum of the edge lengths (m).
    pub length_m: f64,
}

/// Why no route could be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    /// The graph has no nodes.
    #[error("the navigation graph has no nodes")]
    EmptyGraph,
    /// A node id out of range.
    #[error("nav node {node} does not exist (the graph has {nodes} nodes, ids 0..{nodes})")]
    UnknownNode {
        /// The id asked for.
        node: NavNodeId,
        /// Nodes in the graph.
        nodes: usize,
    },
    /// An object id out of range.
    #[error("object {object} does not exist (the graph has {objects} objects)")]
    UnknownObject {
        /// The id asked for.
        object: ObjectId,
        /// Objects in the graph (entries of `object_goals`).
        objects: usize,
    },
    /// The object has no goal node (no node sees it).
    #[error("object {object} has no goal node: no navigation node sees it")]
    NoGoal {
        /// The object.
        object: ObjectId,
    },
    /// Start and goal are in different connected components.
    #[error(
        "no route from nav node {from} to nav node {to}: they are in different connected components ({from_component} and {to_component} of {components}); the graph is disconnected"
    )]
    Disconnected {
        /// Start.
        from: NavNodeId,
        /// Goal.
        to: NavNodeId,
        /// The start's component.
        from_component: u32,
        /// The goal's component.
        to_component: u32,
        /// Components in the graph.
        components: usize,
    },
    /// An edge that cannot be routed over.
    #[error("edge at position {position} ({a}, {b}): {problem}")]
    BadEdge {
        /// Its position in `PathGraph::edges`.
        position: usize,
        /// One end.
        a: NavNodeId,
        /// The other end.
        b: NavNodeId,
        /// What is wrong.
        problem: &'static str,
    },
    /// A query position with a NaN or infinity.
    #[error("position ({x_m}, {y_m}) is not finite")]
    NotFinite {
        /// x (m).
        x_m: f64,
        /// y (m).
        y_m: f64,
    },
}

/// A navigation graph prepared for routing.
#[derive(Clone, Debug)]
pub struct Router {
    graph: UnGraph<(), f64, u32>,
    positions: Vec<[f64; 2]>,
    components: Components,
    /// Factor ≤ 1 on the straight-line heuristic that keeps it admissible and consistent
    /// whatever the edge lengths: `min(1, min_e length_e / ‖a_e − b_e‖)`.
    heuristic_scale: f64,
}

impl Router {
    /// Prepares `path` for routing.
    ///
    /// Errors: [`RouteError::BadEdge`] for an edge with an end out of range or a length that
    /// is negative or not finite.
    ///
    /// # Complexity
    /// O(nodes + edges).
    pub fn new(path: &PathGraph) -> Result<Router, RouteError> {
        let n = path.nodes.len();
        let mut graph = UnGraph::<(), f64, u32>::with_capacity(n, path.edges.len());
        for _ in 0..n {
            graph.add_node(());
        }
        let positions: Vec<[f64; 2]> = path.nodes.iter().map(|n| n.position_xy_m).collect();
        let mut heuristic_scale: f64 = 1.0;
        for (position, e) in path.edges.iter().enumerate() {
            let bad = |problem| RouteError::BadEdge {
                position,
                a: e.a,
                b: e.b,
                problem,
            };
            if e.a.index() >= n || e.b.index() >= n {
                return Err(bad("an end is not a node of the graph"));
            }
            if !(e.length_m.is_finite() && e.length_m >= 0.0) {
                return Err(bad("length_m is negative or not finite"));
            }
            let (pa, pb) = (positions[e.a.index()], positions[e.b.index()]);
            let straight = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
            if straight > 0.0 && straight.is_finite() {
                heuristic_scale = heuristic_scale.min(e.length_m / straight);
            }
            graph.add_edge(
                NodeIndex::new(e.a.index()),
                NodeIndex::new(e.b.index()),
                e.length_m,
            );
        }
        if !positions
            .iter()
            .all(|p| p[0].is_finite() && p[1].is_finite())
        {
            // A heuristic over non-finite positions is meaningless: fall back to Dijkstra.
            heuristic_scale = 0.0;
        }
        Ok(Router {
            graph,
            components: connected_components(path),
            positions,
            heuristic_scale,
        })
    }

    /// Nodes in the graph.
    pub fn node_count(&self) -> usize {
        self.positions.len()
    }

    /// The connected components.
    pub fn components(&self) -> &Components {
        &self.components
    }

    fn check(&self, node: NavNodeId) -> Result<(), RouteError> {
        if self.positions.is_empty() {
            return Err(RouteError::EmptyGraph);
        }
        if node.index() >= self.positions.len() {
            return Err(RouteError::UnknownNode {
                node,
                nodes: self.positions.len(),
            });
        }
        Ok(())
    }

    /// The shortest route from `from` to `to`.
    ///
    /// Arguments: start and goal nodes, the search to run.
    /// Returns: the node sequence (a single node when `from == to`) and its length.
    /// Errors: an unknown node, or [`RouteError::Disconnected`] when no path joins them
    /// (checked on the component labels before any search).
    ///
    /// # Complexity
    /// O((nodes + edges) · log nodes) at worst; A* expands only the nodes whose straight-line
    /// estimate beats the route's length.
    pub fn route(
        &self,
        from: NavNodeId,
        to: NavNodeId,
        algorithm: Algorithm,
    ) -> Result<Route, RouteError> {
        self.check(from)?;
        self.check(to)?;
        let (cf, ct) = (
            self.components.label[from.index()],
            self.components.label[to.index()],
        );
        if cf != ct {
            return Err(RouteError::Disconnected {
                from,
                to,
                from_component: cf,
                to_component: ct,
                components: self.components.count(),
            });
        }
        let goal = NodeIndex::new(to.index());
        let target = self.positions[to.index()];
        let scale = match algorithm {
            Algorithm::Dijkstra => 0.0,
            Algorithm::AStar => self.heuristic_scale,
        };
        let positions = &self.positions;
        let found = petgraph::algo::astar(
            &self.graph,
            NodeIndex::new(from.index()),
            |n| n == goal,
            |e| *e.weight(),
            |n| {
                if scale == 0.0 {
                    return 0.0;
                }
                let p = positions[n.index()];
                scale * (p[0] - target[0]).hypot(p[1] - target[1])
            },
        );
        match found {
            Some((length_m, path)) => Ok(Route {
                nodes: path
                    .into_iter()
                    .map(|n| NavNodeId(n.index() as u32))
                    .collect(),
                length_m,
            }),
            // Same component means connected; kept as an error rather than a panic.
            None => Err(RouteError::Disconnected {
                from,
                to,
                from_component: cf,
                to_component: ct,
                components: self.components.count(),
            }),
        }
    }

    /// Dijkstra's shortest route ([`Router::route`] with [`Algorithm::Dijkstra`]).
    pub fn dijkstra(&self, from: NavNodeId, to: NavNodeId) -> Result<Route, RouteError> {
        self.route(from, to, Algorithm::Dijkstra)
    }

    /// A*'s shortest route ([`Router::route`] with [`Algorithm::AStar`]).
    pub fn astar(&self, from: NavNodeId, to: NavNodeId) -> Result<Route, RouteError> {
        self.route(from, to, Algorithm::AStar)
    }

    /// The shortest route from `from` to `to` that uses none of the edges in `avoid` (node
    /// pairs, lower id first) when there is one, else the plain shortest route (A*, also when
    /// `avoid` is empty): a robot re-planning around an edge it could not drive.
    ///
    /// Errors: as [`Router::route`].
    ///
    /// # Complexity
    /// O((nodes + edges) · log nodes): petgraph's A* with a zero heuristic (Dijkstra) and the
    /// avoided edges at infinite cost, then at most one plain A*.
    pub fn route_avoiding(
        &self,
        from: NavNodeId,
        to: NavNodeId,
        avoid: &std::collections::BTreeSet<(NavNodeId, NavNodeId)>,
    ) -> Result<Route, RouteError> {
        if avoid.is_empty() {
            return self.astar(from, to);
        }
        self.check(from)?;
        self.check(to)?;
        let goal = NodeIndex::new(to.index());
        // An avoided edge costs infinity: a route of finite length uses none of them.
        let found = petgraph::algo::astar(
            &self.graph,
            NodeIndex::new(from.index()),
            |n| n == goal,
            |e| {
                let (a, b) = (
                    NavNodeId(e.source().index() as u32),
                    NavNodeId(e.target().index() as u32),
                );
                if avoid.contains(&(a.min(b), a.max(b))) {
                    f64::INFINITY
                } else {
                    *e.weight()
                }
            },
            |_| 0.0,
        );
        match found {
            Some((length_m, path)) if length_m.is_finite() => Ok(Route {
                nodes: path
                    .into_iter()
                    .map(|n| NavNodeId(n.index() as u32))
                    .collect(),
                length_m,
            }),
            _ => self.astar(from, to),
        }
    }

    /// The neighbours of `node` with the edge lengths (m), for callers that walk the graph.
    pub fn neighbours(&self, node: NavNodeId) -> impl Iterator<Item = (NavNodeId, f64)> + '_ {
        self.graph
            .edges(NodeIndex::new(node.index()))
            .map(|e| (NavNodeId(e.target().index() as u32), *e.weight()))
    }
}

/// The route from `from` to the goal node of `object` (the closest node that sees it,
/// `PathGraph::object_goals`).
pub fn route_to_object(
    router: &Router,
    path: &PathGraph,
    from: NavNodeId,
    object: ObjectId,
    algorithm: Algorithm,
) -> Result<Route, RouteError> {
    if object.index() >= path.object_goals.len() {
        return Err(RouteError::UnknownObject {
            object,
            objects: path.object_goals.len(),
        });
    }
    let goal = path.goal_of(object).ok_or(RouteError::NoGoal { object })?;
    router.route(from, goal, algorithm)
}

/// Where a route starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// At a node.
    Node(NavNodeId),
    /// At a world position (m): the nearest node in line of sight ([`nearest_node`]).
    At([f64; 2]),
}

/// Where a route ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Goal {
    /// At a node.
    Node(NavNodeId),
    /// At an object's goal node.
    Object(ObjectId),
}

/// A planned route with how its ends were chosen (what `opg route` prints).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RoutePlan {
    /// The start node.
    pub from: NavNodeId,
    /// How the start node was chosen from a position, when one was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub from_position: Option<NodeChoice>,
    /// The goal node.
    pub to: NavNodeId,
    /// The object whose goal node it is, when one was asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object: Option<ObjectId>,
    /// The search that ran.
    pub algorithm: Algorithm,
    /// The route.
    pub route: Route,
}

/// Plans a route on a whole graph: resolves the start (a node, or the nearest node in sight of
/// a position on the scene graph's grid) and the goal (a node, or an object's goal node), then
/// searches.
pub fn plan_route(
    graph: &crate::graph::ObjectPathGraph,
    router: &Router,
    start: Start,
    goal: Goal,
    algorithm: Algorithm,
) -> Result<RoutePlan, RouteError> {
    let (from, from_position) = match start {
        Start::Node(n) => (n, None),
        Start::At(xy) => {
            let c = nearest_node(&graph.path, &graph.scene.grid, xy)?;
            (c.node, Some(c))
        }
    };
    let (to, object, route) = match goal {
        Goal::Node(n) => (n, None, router.route(from, n, algorithm)?),
        Goal::Object(o) => {
            let route = route_to_object(router, &graph.path, from, o, algorithm)?;
            let to = route.nodes.last().copied().unwrap_or(from);
            (to, Some(o), route)
        }
    };
    Ok(RoutePlan {
        from,
        from_position,
        to,
        object,
        algorithm,
        route,
    })
}

/// The node chosen for an arbitrary position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NodeChoice {
    /// The node.
    pub node: NavNodeId,
    /// Straight-line distance from the position (m).
    pub distance_m: f64,
    /// Whether the segment to it crosses no occupied cell; `false` when no node among the
    /// [`MAX_SIGHT_CHECKS`] nearest is in sight and the nearest node was taken instead.
    pub line_of_sight: bool,
}

/// How many of the nearest nodes [`nearest_node`] tests for line of sight before it settles
/// for the nearest one (bounds the cost on huge graphs).
pub const MAX_SIGHT_CHECKS: usize = 256;

/// The start node for a robot at `xy_m`: the nearest node in line of sight on `grid`
/// ([`line_of_sight`]), else the nearest node. Ties go to the lower id.
///
/// # Complexity
/// O(nodes log nodes) for the ordering plus O(grid side) per sight test.
pub fn nearest_node(
    path: &PathGraph,
    grid: &OccupancyGrid,
    xy_m: [f64; 2],
) -> Result<NodeChoice, RouteError> {
    if !(xy_m[0].is_finite() && xy_m[1].is_finite()) {
        return Err(RouteError::NotFinite {
            x_m: xy_m[0],
            y_m: xy_m[1],
        });
    }
    if path.nodes.is_empty() {
        return Err(RouteError::EmptyGraph);
    }
    let mut by_distance: Vec<(f64, NavNodeId)> = path
        .nodes
        .iter()
        .map(|n| {
            let p = n.position_xy_m;
            ((p[0] - xy_m[0]).hypot(p[1] - xy_m[1]), n.id)
        })
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for &(d, id) in by_distance.iter().take(MAX_SIGHT_CHECKS) {
        if line_of_sight(grid, xy_m, path.nodes[id.index()].position_xy_m) {
            return Ok(NodeChoice {
                node: id,
                distance_m: d,
                line_of_sight: true,
            });
        }
    }
    let (d, id) = by_distance[0];
    Ok(NodeChoice {
        node: id,
        distance_m: d,
        line_of_sight: false,
    })
}

/// Whether the segment `a_m → b_m` (world xy) crosses no `Occupied` cell of `grid`: an exact
/// walk over every cell the segment touches (Amanatides & Woo, "A Fast Voxel Traversal
/// Algorithm", 1987), after clipping it to the grid. Cells outside the grid and `Unknown`
/// cells do not block sight.
///
/// # Complexity
/// O(width + height).
pub fn line_of_sight(grid: &OccupancyGrid, a_m: [f64; 2], b_m: [f64; 2]) -> bool {
    let s = &grid.spec;
    if s.is_empty()
        || s.resolution_m.is_nan()
        || s.resolution_m <= 0.0
        || grid.cells.len() != s.len()
    {
        return true;
    }
    let to_grid = |p: [f64; 2]| {
        [
            (p[0] - s.origin_xy_m[0]) / s.resolution_m,
            (p[1] - s.origin_xy_m[1]) / s.resolution_m,
        ]
    };
    let (a, b) = (to_grid(a_m), to_grid(b_m));
    if !a.iter().chain(&b).all(|v| v.is_finite()) {
        return false;
    }
    // Liang–Barsky clip to [0, w] × [0, h].
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        let hi = if axis == 0 { s.width } else { s.height } as f64;
        for (p, q) in [(-d[axis], a[axis]), (d[axis], hi - a[axis])] {
            if p == 0.0 {
                if q < 0.0 {
                    return true;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
    }
    if t0 > t1 {
        return true;
    }
    let start = [a[0] + t0 * d[0], a[1] + t0 * d[1]];
    let end = [a[0] + t1 * d[0], a[1] + t1 * d[1]];
    let cell = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
    let (mut ix, mut iy) = (cell(start[0], s.width), cell(start[1], s.height));
    let (ex, ey) = (cell(end[0], s.width), cell(end[1], s.height));
    let dd = [end[0] - start[0], end[1] - start[1]];
    let step = |v: f64| if v > 0.0 { 1i64 } else { -1 };
    let t_first = |v: f64, i: usize, dv: f64| {
        if dv > 0.0 {
            ((i + 1) as f64 - v) / dv
        } else if dv < 0.0 {
            (v - i as f64) / -dv
        } else {
            f64::INFINITY
        }
    };
    let mut t_max = [t_first(start[0], ix, dd[0]), t_first(start[1], iy, dd[1])];
    let t_delta = [
        if dd[0] != 0.0 {
            1.0 / dd[0].abs()
        } else {
            f64::INFINITY
        },
        if dd[1] != 0.0 {
            1.0 / dd[1].abs()
        } else {
            f64::INFINITY
        },
    ];
    // The walk ends at the end cell; the step count bounds it against rounding.
    let steps = ix.abs_diff(ex) + iy.abs_diff(ey);
    for _ in 0..=steps {
        if grid.cells[s.index(ix, iy)] == Cell::Occupied {
            return false;
        }
        if ix == ex && iy == ey {
            break;
        }
        if t_max[0] < t_max[1] {
            let next = ix as i64 + step(dd[0]);
            if next < 0 || next as usize >= s.width {
                break;
            }
            ix = next as usize;
            t_max[0] += t_delta[0];
        } else {
            let next = iy as i64 + step(dd[1]);
            if next < 0 || next as usize >= s.height {
                break;
            }
            iy = next as usize;
            t_max[1] += t_delta[1];
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::example_graph;
    use crate::scene_graph::GridSpec;

    #[test]
    fn example_routes_through_the_doorway() {
        let g = example_graph();
        let r = Router::new(&g.path).unwrap();
        let route = r.astar(NavNodeId(0), NavNodeId(4)).unwrap();
        assert_eq!(route.nodes.first(), Some(&NavNodeId(0)));
        assert_eq!(route.nodes.last(), Some(&NavNodeId(4)));
        assert!(route.nodes.contains(&NavNodeId(2)), "{route:?}");
        let d = r.dijkstra(NavNodeId(0), NavNodeId(4)).unwrap();
        assert!((d.length_m - route.length_m).abs() < 1e-12);
        let same = r.astar(NavNodeId(3), NavNodeId(3)).unwrap();
        assert_eq!(same.nodes, vec![NavNodeId(3)]);
        assert_eq!(same.length_m, 0.0);
        assert!(matches!(
            r.astar(NavNodeId(0), NavNodeId(99)),
            Err(RouteError::UnknownNode { .. })
        ));
    }

    #[test]
    fn route_avoiding_takes_another_way_when_there_is_one() {
        use std::collections::BTreeSet;
        // A square 0–1–2–3–0 with a long edge 1–2: avoiding 0–1 goes round the other side;
        // avoiding every edge at node 0 leaves no way, so the plain shortest route comes back.
        let mut g = example_graph();
        g.path.nodes.truncate(4);
        let e = |a: u32, b: u32, len: f64| crate::path_graph::NavEdge {
            a: NavNodeId(a),
            b: NavNodeId(b),
            length_m: len,
        };
        g.path.edges = vec![e(0, 1, 1.0), e(1, 2, 5.0), e(2, 3, 1.0), e(0, 3, 1.0)];
        g.path.object_goals.clear();
        let r = Router::new(&g.path).unwrap();
        let plain = r
            .route_avoiding(NavNodeId(0), NavNodeId(1), &BTreeSet::new())
            .unwrap();
        assert_eq!(plain.nodes, [0, 1].map(NavNodeId));
        let avoid: BTreeSet<_> = [(NavNodeId(0), NavNodeId(1))].into();
        let round = r
            .route_avoiding(NavNodeId(0), NavNodeId(1), &avoid)
            .unwrap();
        assert_eq!(round.nodes, [0, 3, 2, 1].map(NavNodeId));
        assert!((round.length_m - 7.0).abs() < 1e-12);
        let all: BTreeSet<_> = [(NavNodeId(0), NavNodeId(1)), (NavNodeId(0), NavNodeId(3))].into();
        let back = r.route_avoiding(NavNodeId(0), NavNodeId(1), &all).unwrap();
        assert_eq!(back.nodes, plain.nodes);
        assert!(matches!(
            r.route_avoiding(NavNodeId(0), NavNodeId(9), &avoid),
            Err(RouteError::UnknownNode { .. })
        ));
    }

    #[test]
    fn a_route_between_components_says_so() {
        let mut g = example_graph();
        // Cut node 5 (free space) off: drop its two edges.
        g.path
            .edges
            .retain(|e| e.a != NavNodeId(5) && e.b != NavNodeId(5));
        let r = Router::new(&g.path).unwrap();
        assert_eq!(r.components().count(), 2);
        let e = r.astar(NavNodeId(0), NavNodeId(5)).unwrap_err();
        assert!(
            e.to_string().contains("different connected components"),
            "{e}"
        );
        assert!(matches!(
            e,
            RouteError::Disconnected {
                from_component: 0,
                to_component: 1,
                components: 2,
                ..
            }
        ));
    }

    #[test]
    fn route_to_object_goes_to_its_goal() {
        let g = example_graph();
        let r = Router::new(&g.path).unwrap();
        let route =
            route_to_object(&r, &g.path, NavNodeId(0), ObjectId(7), Algorithm::AStar).unwrap();
        assert_eq!(route.nodes.last().copied(), g.path.goal_of(ObjectId(7)));
        assert!(matches!(
            route_to_object(&r, &g.path, NavNodeId(0), ObjectId(70), Algorithm::AStar),
            Err(RouteError::UnknownObject { .. })
        ));
        let mut p = g.path.clone();
        p.object_goals[7] = None;
        assert_eq!(
            route_to_object(&r, &p, NavNodeId(0), ObjectId(7), Algorithm::AStar),
            Err(RouteError::NoGoal {
                object: ObjectId(7)
            })
        );
    }

    #[test]
    fn sight_is_blocked_by_walls_only() {
        let g = example_graph();
        let grid = &g.scene.grid;
        // Through the wall at x = 4 (y = 1): blocked; through the door gap (y = 2.5): free.
        assert!(!line_of_sight(grid, [3.0, 1.0], [5.0, 1.0]));
        assert!(line_of_sight(grid, [3.0, 2.5], [5.0, 2.5]));
        assert!(line_of_sight(grid, [1.0, 1.0], [3.0, 4.0]));
        // Far outside the grid on both ends, crossing it through a wall.
        assert!(!line_of_sight(grid, [-100.0, 1.0], [100.0, 1.0]));
        assert!(line_of_sight(grid, [-100.0, -50.0], [-90.0, -50.0]));
        // Nodes 2 (doorway, 1.5 m) and 6 (2.0 m) are nearer to (3.8, 1.0) but behind the wall
        // at x = 4; node 0 (2.35 m) is in sight.
        let mut path = g.path.clone();
        path.nodes[1].position_xy_m = [2.0, 4.5];
        let c = nearest_node(&path, grid, [3.8, 1.0]).unwrap();
        assert_eq!((c.node, c.line_of_sight), (NavNodeId(0), true), "{c:?}");
        assert!((c.distance_m - 2.3f64.hypot(0.5)).abs() < 1e-12);
        // Outside the flat every node is behind the outer wall: the nearest, not in sight.
        let c = nearest_node(&path, grid, [-3.0, 1.4]).unwrap();
        assert_eq!((c.node, c.line_of_sight), (NavNodeId(0), false), "{c:?}");
        assert!(nearest_node(&g.path, grid, [f64::NAN, 0.0]).is_err());
    }

    #[test]
    fn sight_agrees_with_dense_sampling() {
        use rand::{RngExt, SeedableRng};
        let spec = GridSpec {
            origin_xy_m: [-1.0, 0.5],
            resolution_m: 0.25,
            width: 17,
            height: 11,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut grid = OccupancyGrid::unknown(spec);
        for c in &mut grid.cells {
            *c = if rng.random_bool(0.08) {
                Cell::Occupied
            } else {
                Cell::Free
            };
        }
        let mut disagreements = 0;
        for _ in 0..2000 {
            let mut p = || [rng.random_range(-2.0..4.0), rng.random_range(-0.5..4.0)];
            let (a, b) = (p(), p());
            // Dense sampling misses corner touches; the exact walk may only be stricter.
            let sampled = (0..=4000).all(|i| {
                let t = i as f64 / 4000.0;
                grid.at_m(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])) != Cell::Occupied
            });
            let exact = line_of_sight(&grid, a, b);
            assert!(!exact || sampled, "{a:?} → {b:?}: exact walk missed a wall");
            if exact != sampled {
                disagreements += 1;
            }
        }
        assert!(disagreements < 20, "{disagreements}");
    }
}
