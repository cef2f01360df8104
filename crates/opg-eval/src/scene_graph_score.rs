//! Scoring the object scene graph against the ground truth of a simulated world
//! (evaluation.md keys `scene_graph.*`).
//!
//! - **Frame**: the graph lives in the map's odometry frame, which drifts (~1 % of the
//!   distance). Room polygons and doors are carried into it by the best-fit rigid transform
//!   `odom_from_world` (2D least squares, Kabsch) between the truth and odometry positions of
//!   every frame; objects by [`super::mapping_score::centres_in_odom_frame`] (per-frame
//!   carry, averaged).
//! - **Rooms**: a grid cell of the graph's interior (any cell a predicted room holds) belongs
//!   to the truth room whose polygon contains its centre (carried back to the world). A
//!   predicted room matches a truth room when their cell IoU ≥ 0.5. Truth rooms with under
//!   0.5 m² of interior were not observed and are left out. Precision = matched predicted /
//!   predicted; recall = matched truth / observed truth.
//! - **Doorways**: a truth door between two observed rooms is found when a predicted
//!   doorway's centre lies within 0.5 m of it.
//! - **Room labels**: the share of matched truth rooms whose predicted room has its type.
//! - **Objects** are matched like the mapping score: label = category and centroid within
//!   0.5 m, one-to-one, greedily by distance.
//! - **Supporters**: over truth objects with a support parent where both are matched, the
//!   share whose graph object lists the parent's match among its supporters.
//! - **Relations**: the truth relation of the same pairs (`on` → `on top of`, `inside` →
//!   `inside`, `next_to` → `next to`, either direction for `next to`), the share whose graph
//!   relation between the two matched objects carries that label; a missing relation counts
//!   as wrong.
//!
//! Totals pool the counts over scenes (micro-averages).

use super::mapping_score::centres_in_odom_frame;
use crate::figure::{NullReasons, ratio};
use opg_core::geometry::point_in_polygon;
use opg_core::recording::Frame;
use opg_core::scene_graph::{RelationLabel, RoomPriors, SceneGraph};
use opg_sim::truth::FrameTruth;
use opg_sim::world::{Relation as TruthRelation, Scene};
use serde::Serialize;
use std::collections::BTreeMap;

/// The IoU for a room match.
pub const ROOM_IOU: f64 = 0.5;
/// The radius for a doorway match (m).
pub const DOOR_RADIUS_M: f64 = 0.5;
/// The radius for an object match (m).
pub const OBJECT_RADIUS_M: f64 = 0.5;
/// Truth rooms with less interior than this were not observed (m²).
pub const MIN_OBSERVED_ROOM_M2: f64 = 0.5;

/// Counts behind the scores of one scene (or of all scenes, pooled).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SceneGraphCounts {
    /// Predicted rooms.
    pub rooms_predicted: usize,
    /// Predicted rooms matching a truth room.
    pub rooms_predicted_matched: usize,
    /// Observed truth rooms.
    pub rooms_truth: usize,
    /// Observed truth rooms matched by a predicted room.
    pub rooms_truth_matched: usize,
    /// Matched truth rooms whose predicted room has their type.
    pub rooms_labelled_right: usize,
    /// Truth doors between observed rooms.
    pub doors_truth: usize,
    /// Of those, found.
    pub doors_found: usize,
    /// Predicted doorways.
    pub doorways_predicted: usize,
    /// Truth support pairs with both objects matched.
    pub support_pairs: usize,
    /// Of those, with the parent among the child's supporters.
    pub support_right: usize,
    /// Of those, with the truth relation between the two.
    pub relation_right: usize,
    /// Matched objects.
    pub objects_matched: usize,
    /// Matched objects whose role (supporter = no truth parent) is right.
    pub roles_right: usize,
}

/// Scene-graph quality of one scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneGraphScore {
    /// Matched predicted rooms / predicted rooms.
    pub room_precision: Option<f64>,
    /// Matched truth rooms / observed truth rooms.
    pub room_recall: Option<f64>,
    /// Found doors / truth doors between observed rooms.
    pub doorway_recall: Option<f64>,
    /// Right room types / matched truth rooms.
    pub room_label_accuracy: Option<f64>,
    /// Right support parents / support pairs.
    pub supporter_accuracy: Option<f64>,
    /// Right relations / support pairs.
    pub relation_accuracy: Option<f64>,
    /// Right roles / matched objects.
    pub role_accuracy: Option<f64>,
    /// The counts.
    pub counts: SceneGraphCounts,
    /// Rotation of the best-fit `odom_from_world` (rad).
    pub odom_from_world_yaw_rad: f64,
    /// RMS residual of the best-fit transform over the trajectory (m): the drift it cannot
    /// absorb.
    pub odom_fit_rms_m: f64,
    /// Wrong support parents (for diagnosis): `"child relation parent → what the graph
    /// has"`, with counts.
    pub support_errors: BTreeMap<String, usize>,
    /// Wrong relations (for diagnosis): `"child relation parent → labels the graph has"`,
    /// with counts.
    pub relation_errors: BTreeMap<String, usize>,
    /// Why each `null` figure is `null`.
    #[serde(skip_serializing_if = "NullReasons::is_empty")]
    pub null_reasons: NullReasons,
}

impl SceneGraphCounts {
    /// The scores of these counts (`None`: the denominator is 0; [`Self::null_reasons`]).
    pub fn scores(&self) -> [Option<f64>; 7] {
        [
            ratio(self.rooms_predicted_matched, self.rooms_predicted),
            ratio(self.rooms_truth_matched, self.rooms_truth),
            ratio(self.doors_found, self.doors_truth),
            ratio(self.rooms_labelled_right, self.rooms_truth_matched),
            ratio(self.support_right, self.support_pairs),
            ratio(self.relation_right, self.support_pairs),
            ratio(self.roles_right, self.objects_matched),
        ]
    }

    /// The names of [`Self::scores`]' figures, in order.
    pub const FIGURES: [&'static str; 7] = [
        "room_precision",
        "room_recall",
        "doorway_recall",
        "room_label_accuracy",
        "supporter_accuracy",
        "relation_accuracy",
        "role_accuracy",
    ];

    /// Why each `null` figure of [`Self::scores`] is `null` (its denominator is 0).
    pub fn null_reasons(&self) -> NullReasons {
        let why = [
            "the graph has no room",
            "no truth room was observed",
            "the scene has no door",
            "no room matched a truth room",
            "no truth support pair has both objects matched",
            "no truth support pair has both objects matched",
            "no object matched a truth object",
        ];
        self.scores()
            .iter()
            .zip(Self::FIGURES.iter().zip(why))
            .filter(|(v, _)| v.is_none())
            .map(|(_, (f, w))| ((*f).to_owned(), w.to_owned()))
            .collect()
    }

    /// Adds another scene's counts.
    pub fn add(&mut self, o: &SceneGraphCounts) {
        self.rooms_predicted += o.rooms_predicted;
        self.rooms_predicted_matched += o.rooms_predicted_matched;
        self.rooms_truth += o.rooms_truth;
        self.rooms_truth_matched += o.rooms_truth_matched;
        self.rooms_labelled_right += o.rooms_labelled_right;
        self.doors_truth += o.doors_truth;
        self.doors_found += o.doors_found;
        self.doorways_predicted += o.doorways_predicted;
        self.support_pairs += o.support_pairs;
        self.support_right += o.support_right;
        self.relation_right += o.relation_right;
        self.objects_matched += o.objects_matched;
        self.roles_right += o.roles_right;
    }
}

/// A 2D rigid transform `p ↦ R(yaw) p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid2 {
    /// Rotation (rad).
    pub yaw_rad: f64,
    /// Translation (m).
    pub t: [f64; 2],
}

impl Rigid2 {
    /// Applies the transform.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            c * p[0] - s * p[1] + self.t[0],
            s * p[0] + c * p[1] + self.t[1],
        ]
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Rigid2 {
        let (s, c) = self.yaw_rad.sin_cos();
        Rigid2 {
            yaw_rad: -self.yaw_rad,
            t: [
                -(c * self.t[0] + s * self.t[1]),
                -(-s * self.t[0] + c * self.t[1]),
            ],
        }
    }
}

/// The least-squares rigid transform taking `from[i]` to `to[i]` (2D Kabsch), with its RMS
/// residual (m). Identity for no pairs.
///
/// # Complexity
/// O(n).
pub fn fit_rigid2(from: &[[f64; 2]], to: &[[f64; 2]]) -> (Rigid2, f64) {
    let n = from.len().min(to.len());
    if n == 0 {
        return (
            Rigid2 {
                yaw_rad: 0.0,
                t: [0.0; 2],
            },
            0.0,
        );
    }
    let mean = |v: &[[f64; 2]]| {
        let s = v[..n]
            .iter()
            .fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n as f64, s[1] / n as f64]
    };
    let (ma, mb) = (mean(from), mean(to));
    let (mut sc, mut ss) = (0.0, 0.0);
    for i in 0..n {
        let a = [from[i][0] - ma[0], from[i][1] - ma[1]];
        let b = [to[i][0] - mb[0], to[i][1] - mb[1]];
        sc += a[0] * b[0] + a[1] * b[1];
        ss += a[0] * b[1] - a[1] * b[0];
    }
    let yaw_rad = ss.atan2(sc);
    let (s, c) = yaw_rad.sin_cos();
    let t = [
        mb[0] - (c * ma[0] - s * ma[1]),
        mb[1] - (s * ma[0] + c * ma[1]),
    ];
    let fit = Rigid2 { yaw_rad, t };
    let sq: f64 = (0..n)
        .map(|i| {
            let p = fit.apply(from[i]);
            (p[0] - to[i][0]).powi(2) + (p[1] - to[i][1]).powi(2)
        })
        .sum();
    (fit, (sq / n as f64).sqrt())
}

/// The best-fit `odom_from_world` of a recording (truth → odometry base positions).
pub fn odom_from_world(frames: &[Frame]) -> (Rigid2, f64) {
    let mut world = Vec::new();
    let mut odom = Vec::new();
    for f in frames {
        if let Some(t) = f.world_from_base_truth {
            world.push([t.translation[0], t.translation[1]]);
            odom.push([
                f.world_from_base_odom.translation[0],
                f.world_from_base_odom.translation[1],
            ]);
        }
    }
    fit_rigid2(&world, &odom)
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Scores `graph` (built from the map of `frames`) against `scene`.
///
/// # Complexity
/// O(cells · log rooms + rooms² + objects²).
pub fn score_scene_graph(
    scene: &Scene,
    frames: &[Frame],
    truth: &[FrameTruth],
    graph: &SceneGraph,
) -> SceneGraphScore {
    let (fit, rms) = odom_from_world(frames);
    let world_from_odom = fit.inverse();
    let spec = graph.grid.spec;
    let area = spec.resolution_m * spec.resolution_m;
    // Truth room of every interior cell; intersection counts.
    let nt = scene.rooms.len();
    let np = graph.rooms.len();
    let mut t_cells = vec![0usize; nt];
    let mut p_cells = vec![0usize; np];
    let mut inter = vec![vec![0usize; np]; nt];
    for (i, r) in graph.room_of_cell.iter().enumerate() {
        let Some(r) = r else { continue };
        let pj = r.0 as usize;
        if pj >= np {
            continue;
        }
        p_cells[pj] += 1;
        let (ix, iy) = spec.coords(i);
        let w = world_from_odom.apply(spec.center_m(ix, iy));
        if let Some(ti) = scene
            .rooms
            .iter()
            .position(|room| point_in_polygon(w, &room.polygon))
        {
            t_cells[ti] += 1;
            inter[ti][pj] += 1;
        }
    }
    let observed: Vec<bool> = t_cells
        .iter()
        .map(|&n| n as f64 * area >= MIN_OBSERVED_ROOM_M2)
        .collect();
    let iou = |ti: usize, pj: usize| {
        let i = inter[ti][pj] as f64;
        let u = (t_cells[ti] + p_cells[pj]) as f64 - i;
        if u > 0.0 { i / u } else { 0.0 }
    };
    let mut c = SceneGraphCounts {
        rooms_predicted: np,
        rooms_truth: observed.iter().filter(|&&o| o).count(),
        doorways_predicted: graph.doorways.len(),
        ..Default::default()
    };
    c.rooms_predicted_matched = (0..np)
        .filter(|&pj| (0..nt).any(|ti| observed[ti] && iou(ti, pj) >= ROOM_IOU))
        .count();
    for ti in (0..nt).filter(|&ti| observed[ti]) {
        let best = (0..np)
            .map(|pj| (iou(ti, pj), pj))
            .filter(|x| x.0 >= ROOM_IOU)
            .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        if let Some((_, pj)) = best {
            c.rooms_truth_matched += 1;
            if graph.rooms[pj].label == scene.rooms[ti].room_type {
                c.rooms_labelled_right += 1;
            }
        }
    }
    let room_index: BTreeMap<u32, usize> = scene
        .rooms
        .iter()
        .enumerate()
        .map(|(i, r)| (r.id, i))
        .collect();
    for d in &scene.doors {
        let both_observed = d
            .rooms
            .iter()
            .all(|id| room_index.get(id).is_some_and(|&i| observed[i]));
        if !both_observed {
            continue;
        }
        c.doors_truth += 1;
        let at = fit.apply(d.position);
        if graph
            .doorways
            .iter()
            .any(|g| (g.center_xy_m[0] - at[0]).hypot(g.center_xy_m[1] - at[1]) <= DOOR_RADIUS_M)
        {
            c.doors_found += 1;
        }
    }
    // Objects: match as the mapping score does.
    let in_odom = centres_in_odom_frame(scene, frames, truth);
    let mut pairs = Vec::new();
    for (ti, t) in scene.objects.iter().enumerate() {
        let Some(&at) = in_odom.get(&t.id) else {
            continue;
        };
        for (gi, g) in graph.objects.iter().enumerate() {
            let d = dist3(g.centroid, at);
            if d <= OBJECT_RADIUS_M && g.label == t.category {
                pairs.push((d, gi, ti));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut g_of_t: BTreeMap<u32, usize> = BTreeMap::new();
    let mut used = vec![false; graph.objects.len()];
    for (_, gi, ti) in pairs {
        let tid = scene.objects[ti].id;
        if !used[gi] && !g_of_t.contains_key(&tid) {
            used[gi] = true;
            g_of_t.insert(tid, gi);
        }
    }
    c.objects_matched = g_of_t.len();
    let mut support_errors = BTreeMap::new();
    let mut relation_errors = BTreeMap::new();
    for t in &scene.objects {
        let Some(&gi) = g_of_t.get(&t.id) else {
            continue;
        };
        let g = &graph.objects[gi];
        let is_supporter = g.role == opg_core::scene_graph::ObjectRole::Supporter;
        if is_supporter == t.support.is_none() {
            c.roles_right += 1;
        }
        let Some(sup) = t.support else { continue };
        let Some(&pi) = g_of_t.get(&sup.parent) else {
            continue;
        };
        c.support_pairs += 1;
        let parent_id = graph.objects[pi].id;
        let parent = &graph.objects[pi];
        if g.supporters.iter().any(|&(s, _)| s == parent_id) {
            c.support_right += 1;
        } else {
            let got: Vec<String> = g
                .supporters
                .iter()
                .map(|&(s, k)| {
                    let l = graph
                        .objects
                        .get(s.0 as usize)
                        .map_or("?", |o| o.label.as_str());
                    format!("{l} ({k:?})")
                })
                .collect();
            let role = if parent.role == opg_core::scene_graph::ObjectRole::Supporter {
                ""
            } else {
                " [parent is regular]"
            };
            *support_errors
                .entry(format!(
                    "{} {} {}{role} → {}",
                    t.category,
                    sup.relation.as_str(),
                    parent.label,
                    if got.is_empty() {
                        "room".into()
                    } else {
                        got.join(", ")
                    }
                ))
                .or_insert(0) += 1;
        }
        let want = match sup.relation {
            TruthRelation::On => RelationLabel::OnTopOf,
            TruthRelation::Inside => RelationLabel::Inside,
            TruthRelation::NextTo => RelationLabel::NextTo,
        };
        let right = graph.relations.iter().any(|r| {
            r.label == want
                && ((r.subject == g.id && r.object == parent_id)
                    || (want == RelationLabel::NextTo
                        && r.subject == parent_id
                        && r.object == g.id))
        });
        if right {
            c.relation_right += 1;
        } else {
            let got: Vec<&str> = graph
                .relations
                .iter()
                .filter(|r| {
                    (r.subject == g.id && r.object == parent_id)
                        || (r.subject == parent_id && r.object == g.id)
                })
                .map(|r| r.label.phrase())
                .collect();
            *relation_errors
                .entry(format!(
                    "{} {} {} → {}",
                    t.category,
                    sup.relation.as_str(),
                    parent.label,
                    if got.is_empty() {
                        "none".into()
                    } else {
                        got.join(", ")
                    }
                ))
                .or_insert(0) += 1;
        }
    }
    let s = c.scores();
    SceneGraphScore {
        room_precision: s[0],
        room_recall: s[1],
        doorway_recall: s[2],
        room_label_accuracy: s[3],
        supporter_accuracy: s[4],
        relation_accuracy: s[5],
        role_accuracy: s[6],
        null_reasons: c.null_reasons(),
        counts: c,
        odom_from_world_yaw_rad: fit.yaw_rad,
        odom_fit_rms_m: rms,
        support_errors,
        relation_errors,
    }
}

/// The generated apartments the room priors are counted over: seeds 1–100 (the evaluation
/// uses 101–105).
pub const PRIOR_GENERATED_SEEDS: std::ops::RangeInclusive<u64> = 1..=100;
/// The realistic floor plans the room priors are counted over: seeds 1001–1100 (the
/// evaluation uses 1–8).
pub const PRIOR_REALISTIC_SEEDS: std::ops::RangeInclusive<u64> = 1001..=1100;

/// Counts object categories per room type over `scenes`; the phrases a labeler may answer
/// are [`opg_core::scene_graph::labels::ROOM_PHRASES`] and the types counted.
pub fn count_room_priors(scenes: &[Scene], source: &str) -> RoomPriors {
    let mut rooms: BTreeMap<String, u64> = BTreeMap::new();
    let mut counts: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    for s in scenes {
        let types: BTreeMap<u32, &str> = s
            .rooms
            .iter()
            .map(|r| (r.id, r.room_type.as_str()))
            .collect();
        for r in &s.rooms {
            *rooms.entry(r.room_type.clone()).or_default() += 1;
        }
        for o in &s.objects {
            if let Some(t) = types.get(&o.room) {
                *counts
                    .entry(o.category.clone())
                    .or_default()
                    .entry((*t).to_string())
                    .or_default() += 1;
            }
        }
    }
    let mut phrases: Vec<String> = opg_core::scene_graph::labels::ROOM_PHRASES
        .iter()
        .map(|p| (*p).to_string())
        .chain(rooms.keys().cloned())
        .collect();
    phrases.sort();
    phrases.dedup();
    RoomPriors {
        format: opg_core::scene_graph::labels::ROOM_PRIORS_FORMAT.into(),
        version: 2,
        source: source.into(),
        phrases,
        rooms,
        counts,
    }
}

/// The training worlds of the bundled room priors: the generated apartments of
/// [`PRIOR_GENERATED_SEEDS`] and the realistic floor plans of [`PRIOR_REALISTIC_SEEDS`], none
/// of them an evaluation scene. No ProcTHOR house: all five are evaluation scenes (the
/// realistic set), so they test the priors on homes they were not counted from.
pub fn room_prior_training_scenes() -> Result<Vec<Scene>, String> {
    use opg_sim::world::generate::{GenerateConfig, generate_apartment};
    use opg_sim::world::realistic::{RealisticConfig, generate_realistic};
    let mut scenes = Vec::new();
    for seed in PRIOR_GENERATED_SEEDS {
        scenes.push(
            generate_apartment(seed, &GenerateConfig::default())
                .map_err(|e| format!("generated seed {seed}: {e}"))?,
        );
    }
    for seed in PRIOR_REALISTIC_SEEDS {
        scenes.push(
            generate_realistic(seed, &RealisticConfig::default())
                .map_err(|e| format!("realistic seed {seed}: {e}"))?,
        );
    }
    Ok(scenes)
}

/// Derives the bundled room priors (`crates/opg-core/data/room-priors.json`) from
/// [`room_prior_training_scenes`].
pub fn derive_room_priors() -> Result<RoomPriors, String> {
    let scenes = room_prior_training_scenes()?;
    Ok(count_room_priors(
        &scenes,
        &format!(
            "object categories per room type, counted over opg_sim::world::generate apartments seeds {}-{} (default config) and opg_sim::world::realistic floor plans seeds {}-{} (default config); no evaluation scene; derived by `cargo run --example derive_room_priors -p opg-eval`",
            PRIOR_GENERATED_SEEDS.start(),
            PRIOR_GENERATED_SEEDS.end(),
            PRIOR_REALISTIC_SEEDS.start(),
            PRIOR_REALISTIC_SEEDS.end(),
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_fit_recovers_a_transform() {
        let truth = Rigid2 {
            yaw_rad: 0.03,
            t: [0.2, -0.1],
        };
        let from: Vec<[f64; 2]> = (0..50)
            .map(|i| [(i as f64 * 0.37).sin() * 5.0, i as f64 * 0.1])
            .collect();
        let to: Vec<_> = from.iter().map(|&p| truth.apply(p)).collect();
        let (fit, rms) = fit_rigid2(&from, &to);
        assert!((fit.yaw_rad - 0.03).abs() < 1e-9);
        assert!((fit.t[0] - 0.2).abs() < 1e-9 && (fit.t[1] + 0.1).abs() < 1e-9);
        assert!(rms < 1e-9);
        let back = fit.inverse().apply(fit.apply([1.0, 2.0]));
        assert!((back[0] - 1.0).abs() < 1e-12 && (back[1] - 2.0).abs() < 1e-12);
    }
}
