//! Supporters and regular objects (paper §III-B, after OpenIN): objects with a large box are
//! supporters and hang off their room; every regular object hangs off one or several nearby
//! supporters — the one it is on or inside, or the one (two, when it stands between them) it
//! is next to — and an orphan off the nearest supporter in its room, else the room itself.

use super::config::ObjectConfig;
use super::model::{ObjectRole, SceneObject, SupportKind};
use crate::ObjectId;

/// Horizontal gap between two boxes' footprints (m); 0 when they overlap.
pub fn footprint_gap_m(a: &SceneObject, b: &SceneObject) -> f64 {
    let gx = (a.bbox_min[0] - b.bbox_max[0]).max(b.bbox_min[0] - a.bbox_max[0]);
    let gy = (a.bbox_min[1] - b.bbox_max[1]).max(b.bbox_min[1] - a.bbox_max[1]);
    gx.max(0.0).hypot(gy.max(0.0))
}

/// 3D gap between two boxes (m); 0 when they overlap.
pub fn box_gap_m(a: &SceneObject, b: &SceneObject) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let g = (a.bbox_min[k] - b.bbox_max[k])
            .max(b.bbox_min[k] - a.bbox_max[k])
            .max(0.0);
        s += g * g;
    }
    s.sqrt()
}

/// The height of an object's top surface (m, world z) from its points: the upper edge of the
/// highest 2 cm height bin holding at least 30 % as many points as the fullest bin; `bbox_max_z`
/// without points.
///
/// Why not the box top: a supporter's fused points often include a few segments of what
/// stands on it (a vase merged into the table), which lift its box far above the surface
/// those objects rest on; a horizontal surface is a dense layer of points, a few merged
/// objects are not.
///
/// # Complexity
/// O(points + bins).
pub fn top_surface_z_m(points: &[[f32; 3]], bbox_max_z: f64) -> f64 {
    const BIN_M: f64 = 0.02;
    let zs: Vec<f64> = points
        .iter()
        .map(|p| f64::from(p[2]))
        .filter(|z| z.is_finite())
        .collect();
    let Some(lo) = zs.iter().copied().reduce(f64::min) else {
        return bbox_max_z;
    };
    let hi = zs.iter().copied().fold(lo, f64::max);
    let n = (((hi - lo) / BIN_M).floor() as usize + 1).min(4096);
    let mut bins = vec![0usize; n];
    for z in &zs {
        bins[(((z - lo) / BIN_M).floor() as usize).min(n - 1)] += 1;
    }
    let max = bins.iter().copied().max().unwrap_or(0);
    let top = (0..n)
        .rev()
        .find(|&b| bins[b] * 10 >= max * 3)
        .unwrap_or(n - 1);
    (lo + (top + 1) as f64 * BIN_M).min(bbox_max_z)
}

/// Share of `a`'s footprint inside `b`'s.
pub fn footprint_share(a: &SceneObject, b: &SceneObject) -> f64 {
    let mut inter = 1.0;
    let mut area = 1.0;
    for k in 0..2 {
        inter *= (a.bbox_max[k].min(b.bbox_max[k]) - a.bbox_min[k].max(b.bbox_min[k])).max(0.0);
        area *= (a.bbox_max[k] - a.bbox_min[k]).max(1e-6);
    }
    inter / area
}

/// Whether `obj`'s centroid lies in `sup`'s footprint grown by `margin_m`.
pub fn centroid_over(obj: &SceneObject, sup: &SceneObject, margin_m: f64) -> bool {
    (0..2).all(|k| {
        obj.centroid[k] >= sup.bbox_min[k] - margin_m
            && obj.centroid[k] <= sup.bbox_max[k] + margin_m
    })
}

/// How `obj` rests on `sup`, if it does, with a cost (lower = better, m).
///
/// - `On`: the centroid is over `sup`'s footprint (grown by `footprint_margin_m`) and the
///   object's bottom is within `on_tolerance_m` of `sup_top_z_m` ([`top_surface_z_m`]).
/// - `Inside`: the centroid is over the footprint itself, at least half the object's
///   footprint lies in it, and the object's bottom is between `sup`'s bottom (plus 2 cm: the
///   lowest shelf board) and its top surface — not an object on the floor beside it whose
///   box overlaps.
/// - `NextTo`: the footprints are at most `next_to_m` apart.
pub fn support_of(
    obj: &SceneObject,
    sup: &SceneObject,
    sup_top_z_m: f64,
    cfg: &ObjectConfig,
) -> Option<(SupportKind, f64)> {
    let tol = cfg.on_tolerance_m;
    if centroid_over(obj, sup, cfg.footprint_margin_m) {
        let bottom = obj.bbox_min[2];
        let gap = (bottom - sup_top_z_m).abs();
        if gap <= tol {
            return Some((SupportKind::On, gap));
        }
        if bottom > sup_top_z_m {
            // Above the surface without touching it: not supported by it.
            return None;
        }
        if centroid_over(obj, sup, 0.0)
            && footprint_share(obj, sup) >= 0.5
            && bottom >= sup.bbox_min[2] + 0.02
        {
            return Some((SupportKind::Inside, 0.0));
        }
    }
    let gap = footprint_gap_m(obj, sup);
    (gap <= cfg.next_to_m).then_some((SupportKind::NextTo, gap))
}

/// Assigns roles by box volume (paper §III-B: "determined based on the estimated volume of
/// each object's 3D bounding box").
pub fn assign_roles(objects: &mut [SceneObject], cfg: &ObjectConfig) {
    for o in objects {
        o.role = if o.volume_m3 >= cfg.supporter_min_volume_m3 {
            ObjectRole::Supporter
        } else {
            ObjectRole::Regular
        };
    }
}

/// Attaches every regular object to its supporters (paper §III-B: "associated with one or
/// multiple nearby supporters according to their spatial proximity").
///
/// Rules, in order, among the supporters in the object's room (any room when it has none):
/// 1. `On` / `Inside` one supporter ([`support_of`]); among several, the lowest cost (the
///    top nearest the object's bottom — a book on a box on a shelf), ties by lower id;
/// 2. `NextTo` the nearest supporter within `next_to_m`, and also the second nearest when
///    its gap is within `between_slack_m` of the first's (between two);
/// 3. `Nearest`: the nearest supporter in its room (an orphan);
/// 4. none: the object hangs off its room only.
///
/// # Complexity
/// O(regular × supporters).
///
/// `top_z_m[i]` is object `i`'s top surface ([`top_surface_z_m`]).
pub fn assign_supporters(objects: &mut [SceneObject], top_z_m: &[f64], cfg: &ObjectConfig) {
    let supporters: Vec<usize> = (0..objects.len())
        .filter(|&i| objects[i].role == ObjectRole::Supporter)
        .collect();
    for i in 0..objects.len() {
        if objects[i].role != ObjectRole::Regular {
            objects[i].supporters.clear();
            continue;
        }
        let o = &objects[i];
        let same_room = |s: &SceneObject| o.room.is_none() || s.room == o.room;
        let mut rest: Vec<(u8, f64, ObjectId, SupportKind)> = Vec::new();
        let mut nearest: Option<(f64, ObjectId)> = None;
        for &j in &supporters {
            let s = &objects[j];
            if !same_room(s) {
                continue;
            }
            let gap = footprint_gap_m(o, s);
            if nearest.is_none_or(|(g, id)| gap < g || (gap == g && s.id < id)) {
                nearest = Some((gap, s.id));
            }
            let top = top_z_m.get(j).copied().unwrap_or(s.bbox_max[2]);
            if let Some((kind, cost)) = support_of(o, s, top, cfg) {
                let rank = u8::from(kind == SupportKind::NextTo);
                rest.push((rank, cost, s.id, kind));
            }
        }
        rest.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let chosen: Vec<(ObjectId, SupportKind)> = match rest.first() {
            Some(&(0, _, id, kind)) => vec![(id, kind)],
            Some(&(_, g0, id0, _)) => {
                let mut v = vec![(id0, SupportKind::NextTo)];
                if let Some(&(1, g1, id1, _)) = rest.get(1)
                    && g1 <= g0 + cfg.between_slack_m
                {
                    v.push((id1, SupportKind::NextTo));
                }
                v
            }
            None => nearest
                .map(|(_, id)| vec![(id, SupportKind::Nearest)])
                .unwrap_or_default(),
        };
        objects[i].supporters = chosen;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A test object: a box from `min` to `max`.
    pub(crate) fn obj(id: u32, label: &str, min: [f64; 3], max: [f64; 3]) -> SceneObject {
        let centroid = [0, 1, 2].map(|k| (min[k] + max[k]) / 2.0);
        SceneObject {
            id: ObjectId(id),
            label: label.into(),
            caption: format!("a {label}"),
            centroid,
            bbox_min: min,
            bbox_max: max,
            volume_m3: (0..3).map(|k| max[k] - min[k]).product(),
            feature: vec![1.0],
            point_count: 100,
            detection_count: 5,
            role: ObjectRole::Regular,
            room: None,
            supporters: Vec::new(),
        }
    }

    fn assign(objects: &mut [SceneObject]) {
        let cfg = ObjectConfig::default();
        assign_roles(objects, &cfg);
        let tops: Vec<f64> = objects.iter().map(|o| o.bbox_max[2]).collect();
        assign_supporters(objects, &tops, &cfg);
    }

    #[test]
    fn cup_between_two_tables() {
        // Two 1 m × 0.8 m tables 0.3 m apart; a cup on the floor in the gap.
        let mut v = vec![
            obj(0, "table", [0.0, 0.0, 0.0], [1.0, 0.8, 0.75]),
            obj(1, "table", [1.3, 0.0, 0.0], [2.3, 0.8, 0.75]),
            obj(2, "cup", [1.1, 0.35, 0.0], [1.2, 0.45, 0.1]),
        ];
        assign(&mut v);
        assert_eq!(v[0].role, ObjectRole::Supporter);
        assert_eq!(v[2].role, ObjectRole::Regular);
        assert_eq!(
            v[2].supporters,
            vec![
                (ObjectId(0), SupportKind::NextTo),
                (ObjectId(1), SupportKind::NextTo)
            ],
            "equal gaps: lower id first"
        );
        // Nearer the second table, that one comes first.
        v[2] = obj(2, "cup", [1.15, 0.35, 0.0], [1.25, 0.45, 0.1]);
        assign(&mut v);
        assert_eq!(
            v[2].supporters,
            vec![
                (ObjectId(1), SupportKind::NextTo),
                (ObjectId(0), SupportKind::NextTo)
            ]
        );
        // Moved onto the first table, it is on that one only.
        v[2] = obj(2, "cup", [0.4, 0.35, 0.75], [0.5, 0.45, 0.85]);
        assign(&mut v);
        assert_eq!(v[2].supporters, vec![(ObjectId(0), SupportKind::On)]);
    }

    #[test]
    fn top_surface_ignores_a_few_points_above() {
        // A table top at 0.75 m (dense) and a vase's 20 points up to 1.05 m.
        let mut pts = Vec::new();
        for i in 0..400 {
            pts.push([(i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 0.745]);
        }
        for i in 0..60 {
            pts.push([0.0, 0.0, i as f32 * 0.0125]);
        }
        for i in 0..20 {
            pts.push([0.5, 0.5, 0.76 + i as f32 * 0.015]);
        }
        let top = top_surface_z_m(&pts, 1.05);
        assert!((top - 0.75).abs() < 0.03, "{top}");
        assert_eq!(top_surface_z_m(&[], 0.9), 0.9);
    }

    #[test]
    fn book_inside_a_shelf() {
        let mut v = vec![
            obj(0, "shelf", [0.0, 0.0, 0.0], [0.9, 0.35, 1.8]),
            obj(1, "book", [0.2, 0.05, 0.8], [0.36, 0.29, 0.84]),
            obj(2, "vase", [0.3, 0.1, 1.8], [0.45, 0.25, 2.1]),
            obj(3, "plant", [3.0, 3.0, 0.0], [3.3, 3.3, 0.6]),
        ];
        assign(&mut v);
        assert_eq!(v[1].supporters, vec![(ObjectId(0), SupportKind::Inside)]);
        assert_eq!(v[2].supporters, vec![(ObjectId(0), SupportKind::On)]);
        assert_eq!(
            v[3].supporters,
            vec![(ObjectId(0), SupportKind::Nearest)],
            "an orphan hangs off the nearest supporter"
        );
        // With the shelf in another room, the orphan hangs off its room only.
        v[0].room = Some(crate::RoomId(0));
        v[3].room = Some(crate::RoomId(1));
        let tops: Vec<f64> = v.iter().map(|o| o.bbox_max[2]).collect();
        assign_supporters(&mut v, &tops, &ObjectConfig::default());
        assert!(v[3].supporters.is_empty());
    }
}
