//! The top-down picture of a [`ScenePicture`]: rooms by type, walls, doors, furniture footprints,
//! objects by relation, an optional trajectory, a legend and a scale bar.

use super::RenderError;
use super::canvas::{
    Anchor, Canvas, CanvasLayout, LegendEntry, LineCap, PxBox, Rgb, Style, Swatch, TextStyle,
    text_box_px,
};
use super::raster::svg_to_png;
use crate::picture::{PictureObject, Relation, ScenePicture};
use opg_core::geometry::{
    point_in_polygon, point_polygon_boundary_distance, point_segment_distance,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What to draw and how large.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Width of the picture (px); the scale follows from it.
    pub width_px: u32,
    /// Draw room, furniture and object labels.
    pub labels: bool,
    /// A path `[x, y]` (m, world frame) drawn as a thin line with start and end markers.
    pub trajectory: Option<Vec<[f64; 2]>>,
    /// Title of the picture; the scene's name when `None`.
    pub title: Option<String>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width_px: 1400,
            labels: true,
            trajectory: None,
            title: None,
        }
    }
}

/// Wall colour.
pub const WALL_COLOR: Rgb = Rgb(38, 38, 38);
/// Door marker colour.
pub const DOOR_COLOR: Rgb = Rgb(242, 133, 0);
/// Fill of furniture footprints (supporters).
pub const SUPPORTER_FILL: Rgb = Rgb(214, 196, 166);
/// Outline of furniture footprints.
pub const SUPPORTER_STROKE: Rgb = Rgb(110, 88, 60);
/// Trajectory colour.
pub const TRAJECTORY_COLOR: Rgb = Rgb(31, 78, 156);
/// Trajectory start marker colour.
pub const START_COLOR: Rgb = Rgb(30, 150, 60);
/// Trajectory end marker colour.
pub const END_COLOR: Rgb = Rgb(120, 40, 160);

/// Lower-case type with spaces, underscores and dashes removed (`LivingRoom` and
/// `living room` are one type).
fn type_key(room_type: &str) -> String {
    room_type
        .chars()
        .filter(|c| !matches!(c, ' ' | '_' | '-'))
        .flat_map(char::to_lowercase)
        .collect()
}

/// The pale fill of a room type: a fixed colour for common types, and for any other type one
/// of a fixed set picked by a stable hash of its name (FNV-1a), so a type always gets the
/// same colour.
pub fn room_fill(room_type: &str) -> Rgb {
    let key = type_key(room_type);
    match key.as_str() {
        "kitchen" => Rgb(253, 233, 196),
        "livingroom" | "lounge" => Rgb(218, 236, 208),
        "bedroom" => Rgb(214, 226, 247),
        "bathroom" | "toilet" => Rgb(206, 237, 238),
        "diningroom" => Rgb(247, 218, 212),
        "hallway" | "hall" | "corridor" | "entrance" => Rgb(234, 232, 226),
        "office" | "study" => Rgb(233, 222, 244),
        _ => {
            const OTHERS: [Rgb; 6] = [
                Rgb(242, 239, 196),
                Rgb(230, 220, 204),
                Rgb(214, 233, 223),
                Rgb(240, 216, 231),
                Rgb(222, 222, 240),
                Rgb(240, 228, 212),
            ];
            let h = key.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
            });
            OTHERS[(h % OTHERS.len() as u64) as usize]
        }
    }
}

/// Outline of a room of this fill: the fill darkened.
fn room_outline(fill: Rgb) -> Rgb {
    let d = |c: u8| (f64::from(c) * 0.62) as u8;
    Rgb(d(fill.0), d(fill.1), d(fill.2))
}

/// The dot colour of an object resting on, inside or next to its parent.
pub fn relation_color(relation: Relation) -> Rgb {
    match relation {
        Relation::On => Rgb(214, 39, 40),
        Relation::Inside => Rgb(31, 119, 180),
        Relation::NextTo => Rgb(44, 160, 44),
    }
}

/// Interior points of a polygon for a label, best first: cell centres of a 32×32 grid over the
/// bounding box that lie inside, ranked by distance to the boundary (a grid search for the pole
/// of inaccessibility, so an L-shaped room's label lands inside one of its arms).
///
/// Complexity: O(32² · n) for n corners.
pub fn label_points(polygon: &[[f64; 2]]) -> Vec<[f64; 2]> {
    const N: usize = 32;
    let finite: Vec<[f64; 2]> = polygon
        .iter()
        .copied()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .collect();
    if finite.len() < 3 {
        return finite.first().copied().into_iter().collect();
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &finite {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let mut scored: Vec<(f64, [f64; 2])> = Vec::new();
    for i in 0..N {
        for j in 0..N {
            let p = [
                x0 + (x1 - x0) * (i as f64 + 0.5) / N as f64,
                y0 + (y1 - y0) * (j as f64 + 0.5) / N as f64,
            ];
            if point_in_polygon(p, &finite) {
                scored.push((point_polygon_boundary_distance(p, &finite), p));
            }
        }
    }
    // Stable sort: equal clearances keep grid order, so the result is deterministic.
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    if scored.is_empty() {
        // A sliver thinner than a grid cell: fall back to the vertex mean.
        let n = finite.len() as f64;
        let c = finite
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0] / n, s[1] + p[1] / n]);
        return vec![c];
    }
    scored.into_iter().map(|(_, p)| p).collect()
}

fn finite2(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn bbox_px(points: &[[f64; 2]]) -> PxBox {
    points
        .iter()
        .fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        })
}

fn overlaps(a: &PxBox, b: &PxBox) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// World bounds of everything drawn: rooms, walls (with their thickness) and the trajectory.
fn drawing_bounds(scene: &ScenePicture, opts: &RenderOptions) -> [f64; 4] {
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    let mut add = |p: [f64; 2], pad: f64| {
        if finite2(p) && pad.is_finite() {
            b = [
                b[0].min(p[0] - pad),
                b[1].min(p[1] - pad),
                b[2].max(p[0] + pad),
                b[3].max(p[1] + pad),
            ];
        }
    };
    for p in scene.rooms.iter().flat_map(|r| &r.polygon) {
        add(*p, 0.0);
    }
    for w in &scene.walls {
        add(w.start, w.thickness_m / 2.0);
        add(w.end, w.thickness_m / 2.0);
    }
    for p in opts.trajectory.iter().flatten() {
        add(*p, 0.1);
    }
    if b[0] > b[2] { [0.0, 0.0, 1.0, 1.0] } else { b }
}

/// The scene as a deterministic SVG document (see [`RenderOptions`]).
///
/// Drawn bottom to top: room fills (by type, [`room_fill`]), furniture footprints (objects with
/// no support parent or that others rest on), walls to scale (at least 2 px), doors (an orange
/// mark across the opening with the swing of the leaf), the trajectory, object dots (by
/// relation, [`relation_color`]), then labels: room types at an interior point, furniture
/// categories, and object categories where they do not overlap an earlier label. A title band,
/// a legend and a scale bar frame the map. Values that are not finite are skipped, so an
/// unvalidated scene still gives a document.
pub fn scene_svg(scene: &ScenePicture, opts: &RenderOptions) -> String {
    let title = opts.title.clone().unwrap_or_else(|| scene.name.clone());
    let mut canvas = Canvas::new(
        drawing_bounds(scene, opts),
        CanvasLayout {
            width_px: opts.width_px,
            margin_px: 24.0,
            header_px: 34.0,
        },
    );
    let tf = *canvas.transform();

    // Rooms.
    for room in &scene.rooms {
        if !room.polygon.iter().all(|p| finite2(*p)) {
            continue;
        }
        let fill = room_fill(&room.room_type);
        canvas.polygon(
            &room.polygon,
            &Style::fill(fill).with_stroke(room_outline(fill), 1.0),
        );
    }

    // Furniture: objects standing on the floor and objects that others rest on.
    let parents: BTreeSet<u32> = scene
        .objects
        .iter()
        .filter_map(|o| o.support.map(|s| s.parent))
        .collect();
    let is_supporter = |o: &PictureObject| o.support.is_none() || parents.contains(&o.id);
    let mut supporter_boxes: Vec<PxBox> = Vec::new();
    for o in scene.objects.iter().filter(|o| is_supporter(o)) {
        let c = [o.center[0], o.center[1]];
        if !finite2(c) || !o.size.iter().all(|s| s.is_finite()) || !o.yaw_rad.is_finite() {
            continue;
        }
        canvas.rotated_rect(
            c,
            [o.size[0], o.size[1]],
            o.yaw_rad,
            &Style::fill(SUPPORTER_FILL)
                .with_stroke(SUPPORTER_STROKE, 1.5)
                .with_opacity(0.92),
        );
        let corners: Vec<[f64; 2]> = o.footprint().iter().map(|p| tf.point(*p)).collect();
        supporter_boxes.push(bbox_px(&corners));
    }

    // Walls to scale; butt ends keep door gaps exact, and a square at each junction closes
    // the notch that butt ends would leave at a corner.
    let mut junctions: BTreeMap<(i64, i64), (u32, f64, f64)> = BTreeMap::new();
    let mut wall_px_sum = 0.0;
    let mut wall_count = 0.0;
    for w in &scene.walls {
        if !finite2(w.start) || !finite2(w.end) || !w.thickness_m.is_finite() {
            continue;
        }
        let width_px = tf.length(w.thickness_m).max(2.0);
        wall_px_sum += width_px;
        wall_count += 1.0;
        canvas.line(w.start, w.end, &Style::stroke(WALL_COLOR, width_px));
        let yaw = (w.end[1] - w.start[1]).atan2(w.end[0] - w.start[0]);
        for p in [w.start, w.end] {
            // Millimetre keys: endpoints that meet are equal to far better than 1 mm.
            let key = (
                (p[0] * 1000.0).round() as i64,
                (p[1] * 1000.0).round() as i64,
            );
            let e = junctions.entry(key).or_insert((0, 0.0, yaw));
            e.0 += 1;
            e.1 = e.1.max(width_px / tf.px_per_m);
        }
    }
    for (&(kx, ky), &(count, side_m, yaw)) in &junctions {
        if count >= 2 {
            let p = [kx as f64 / 1000.0, ky as f64 / 1000.0];
            canvas.rotated_rect(p, [side_m, side_m], yaw, &Style::fill(WALL_COLOR));
        }
    }
    let wall_px = if wall_count > 0.0 {
        wall_px_sum / wall_count
    } else {
        3.0
    };

    // Doors: the opening lies along the nearest boundary edge of the rooms it joins.
    for d in &scene.doors {
        let p = d.position;
        if !finite2(p) || !d.width_m.is_finite() || d.width_m <= 0.0 {
            continue;
        }
        let mut best: Option<(f64, [f64; 2])> = None;
        for room in d.rooms.iter().filter_map(|id| scene.room(*id)) {
            let n = room.polygon.len();
            for i in 0..n {
                let (a, b) = (room.polygon[i], room.polygon[(i + 1) % n]);
                let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                if len.is_nan() || len <= 1e-9 {
                    continue;
                }
                let dist = point_segment_distance(p, a, b);
                if best.is_none_or(|(bd, _)| dist < bd) {
                    best = Some((dist, [(b[0] - a[0]) / len, (b[1] - a[1]) / len]));
                }
            }
        }
        let Some((_, dir)) = best else {
            canvas.circle(p, 5.0, &Style::fill(DOOR_COLOR));
            continue;
        };
        let half = d.width_m / 2.0;
        let jamb_a = [p[0] - dir[0] * half, p[1] - dir[1] * half];
        let jamb_b = [p[0] + dir[0] * half, p[1] + dir[1] * half];
        let mut normal = [-dir[1], dir[0]];
        // Swing into the first room, so the leaf is drawn on a definite side.
        if let Some(room) = d.rooms.first().and_then(|id| scene.room(*id)) {
            let probe = [
                p[0] + normal[0] * half.min(0.3),
                p[1] + normal[1] * half.min(0.3),
            ];
            if !point_in_polygon(probe, &room.polygon) {
                normal = [-normal[0], -normal[1]];
            }
        }
        let leaf_end = [
            jamb_a[0] + normal[0] * d.width_m,
            jamb_a[1] + normal[1] * d.width_m,
        ];
        canvas.line(
            jamb_a,
            jamb_b,
            &Style::stroke(DOOR_COLOR, (wall_px * 0.6).max(3.0)),
        );
        canvas.line(
            jamb_a,
            leaf_end,
            &Style::stroke(DOOR_COLOR, 2.0).with_cap(LineCap::Round),
        );
        canvas.arc(
            jamb_a,
            leaf_end,
            jamb_b,
            &Style::stroke(DOOR_COLOR, 1.2).with_dash(4.0, 3.0),
        );
    }

    // Trajectory.
    let trajectory: Vec<[f64; 2]> = opts
        .trajectory
        .iter()
        .flatten()
        .copied()
        .filter(|p| finite2(*p))
        .collect();
    if let (Some(&start), Some(&end)) = (trajectory.first(), trajectory.last()) {
        canvas.polyline(
            &trajectory,
            &Style::stroke(TRAJECTORY_COLOR, 1.5)
                .with_cap(LineCap::Round)
                .with_opacity(0.85),
        );
        // Rings, so that they are not mistaken for object dots.
        canvas.circle(
            start,
            6.0,
            &Style::fill(Rgb::WHITE).with_stroke(START_COLOR, 3.5),
        );
        canvas.circle(
            end,
            6.0,
            &Style::fill(Rgb::WHITE).with_stroke(END_COLOR, 3.5),
        );
    }

    // Objects that rest on a parent: dots, reserved so that labels do not cover them.
    let regular: Vec<(&PictureObject, Relation)> = scene
        .objects
        .iter()
        .filter(|o| !is_supporter(o))
        .filter_map(|o| o.support.map(|s| (o, s.relation)))
        .filter(|(o, _)| finite2([o.center[0], o.center[1]]))
        .collect();
    const DOT_R_PX: f64 = 4.5;
    for (o, rel) in &regular {
        let c = [o.center[0], o.center[1]];
        canvas.circle(
            c,
            DOT_R_PX,
            &Style::fill(relation_color(*rel)).with_stroke(Rgb::WHITE, 1.2),
        );
        let q = tf.point(c);
        canvas.reserve_px([
            q[0] - DOT_R_PX,
            q[1] - DOT_R_PX,
            q[0] + DOT_R_PX,
            q[1] + DOT_R_PX,
        ]);
    }

    if opts.labels {
        // Room types, at the most interior point whose label box is inside the room and clear
        // of furniture and dots.
        let room_style = TextStyle::label(19.0).bold().with_color(Rgb(55, 55, 55));
        for room in &scene.rooms {
            if !room.polygon.iter().all(|p| finite2(*p)) {
                continue;
            }
            let text = room.room_type.as_str();
            let candidates = label_points(&room.polygon);
            let fits = |q: [f64; 2]| {
                let b = text_box_px(q, text, &room_style);
                let corners_inside = [[b[0], b[1]], [b[2], b[1]], [b[0], b[3]], [b[2], b[3]]]
                    .iter()
                    .all(|c| {
                        let w = [
                            tf.min_x_m + (c[0] - tf.left_px) / tf.px_per_m,
                            tf.max_y_m - (c[1] - tf.top_px) / tf.px_per_m,
                        ];
                        point_in_polygon(w, &room.polygon)
                    });
                corners_inside
                    && canvas.is_free_px(&b)
                    && !supporter_boxes.iter().any(|s| overlaps(s, &b))
            };
            let chosen = candidates
                .iter()
                .map(|p| tf.point(*p))
                .find(|q| fits(*q))
                .or_else(|| candidates.first().map(|p| tf.point(*p)));
            if let Some(q) = chosen {
                canvas.place_label(&[(q, Anchor::Middle)], text, &room_style, true);
            }
        }

        // Furniture categories: on the footprint, else just below or above it.
        let sup_style = TextStyle::label(13.0).with_color(Rgb(84, 60, 30));
        let mut k = 0;
        for o in scene.objects.iter().filter(|o| is_supporter(o)) {
            let c = [o.center[0], o.center[1]];
            if !finite2(c) || !o.size.iter().all(|s| s.is_finite()) || !o.yaw_rad.is_finite() {
                continue;
            }
            let b = supporter_boxes[k];
            k += 1;
            let q = tf.point(c);
            let h = sup_style.size_px * 0.75;
            let cands = [
                (q, Anchor::Middle),
                ([q[0], b[3] + h], Anchor::Middle),
                ([q[0], b[1] - h], Anchor::Middle),
                ([b[2] + 4.0, q[1]], Anchor::Start),
                ([b[0] - 4.0, q[1]], Anchor::End),
            ];
            canvas.place_label(&cands, &o.category, &sup_style, true);
        }

        // Object categories beside their dot, skipped where every side is taken.
        let obj_style = TextStyle::label(11.0);
        for (o, rel) in &regular {
            let q = tf.point([o.center[0], o.center[1]]);
            let g = DOT_R_PX + 3.0;
            let cands = [
                ([q[0] + g, q[1]], Anchor::Start),
                ([q[0] - g, q[1]], Anchor::End),
                ([q[0], q[1] - g - 5.0], Anchor::Middle),
                ([q[0], q[1] + g + 5.0], Anchor::Middle),
            ];
            let style = obj_style.with_color(darken(relation_color(*rel)));
            canvas.place_label(&cands, &o.category, &style, false);
        }
    }

    // Title, legend and scale bar.
    let supporters = scene.objects.iter().filter(|o| is_supporter(o)).count();
    let subtitle = if scene.source.trim().is_empty() {
        format!(
            "{} rooms · {} objects",
            scene.rooms.len(),
            scene.objects.len()
        )
    } else {
        format!(
            "{} · {} rooms · {} objects",
            scene.source,
            scene.rooms.len(),
            scene.objects.len()
        )
    };
    canvas.set_title(title, Some(subtitle));
    let mut legend = Vec::new();
    let mut seen = BTreeSet::new();
    let mut types: Vec<&str> = Vec::new();
    for r in &scene.rooms {
        if seen.insert(type_key(&r.room_type)) {
            types.push(&r.room_type);
        }
    }
    types.sort_by_key(|t| type_key(t));
    for t in types {
        let fill = room_fill(t);
        legend.push(LegendEntry {
            swatch: Swatch::Area {
                fill,
                stroke: room_outline(fill),
            },
            label: t.to_string(),
        });
    }
    if !scene.walls.is_empty() {
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: WALL_COLOR,
                width_px: 5.0,
            },
            label: "wall".into(),
        });
    }
    if !scene.doors.is_empty() {
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: DOOR_COLOR,
                width_px: 4.0,
            },
            label: "door".into(),
        });
    }
    if supporters > 0 {
        legend.push(LegendEntry {
            swatch: Swatch::Area {
                fill: SUPPORTER_FILL,
                stroke: SUPPORTER_STROKE,
            },
            label: "furniture".into(),
        });
    }
    let relations: BTreeSet<Relation> = regular.iter().map(|(_, r)| *r).collect();
    for rel in relations {
        let label = match rel {
            Relation::On => "object on",
            Relation::Inside => "object inside",
            Relation::NextTo => "object next to",
        };
        legend.push(LegendEntry {
            swatch: Swatch::Dot {
                color: relation_color(rel),
            },
            label: label.into(),
        });
    }
    if !trajectory.is_empty() {
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: TRAJECTORY_COLOR,
                width_px: 2.0,
            },
            label: "trajectory".into(),
        });
        legend.push(LegendEntry {
            swatch: Swatch::Ring { color: START_COLOR },
            label: "start".into(),
        });
        legend.push(LegendEntry {
            swatch: Swatch::Ring { color: END_COLOR },
            label: "end".into(),
        });
    }
    canvas.set_legend(legend);
    canvas.set_scale_bar(true);
    canvas.finish()
}

/// A darker shade for text in a marker's colour (readable on the white halo).
fn darken(c: Rgb) -> Rgb {
    let d = |v: u8| (f64::from(v) * 0.7) as u8;
    Rgb(d(c.0), d(c.1), d(c.2))
}

/// The picture format named by a path's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PictureFormat {
    /// `.svg`
    Svg,
    /// `.png`
    Png,
}

impl PictureFormat {
    /// The format for `path` (`.svg` or `.png`, any case), or
    /// [`RenderError::UnknownExtension`].
    pub fn from_path(path: &Path) -> Result<PictureFormat, RenderError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "svg" => Ok(PictureFormat::Svg),
            "png" => Ok(PictureFormat::Png),
            _ => Err(RenderError::UnknownExtension {
                path: path.display().to_string(),
                extension: ext,
            }),
        }
    }
}

/// Writes an SVG document to `path` as SVG or PNG by its extension, atomically (a reader never
/// sees half a file). The extension is checked before anything is rendered or written.
pub fn write_picture(svg: &str, path: &Path) -> Result<(), RenderError> {
    let bytes = match PictureFormat::from_path(path)? {
        PictureFormat::Svg => svg.as_bytes().to_vec(),
        PictureFormat::Png => svg_to_png(svg)?,
    };
    opg_core::atomic::write_atomic(path, &bytes).map_err(|source| RenderError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Draws the scene ([`scene_svg`]) and writes it to `path` as `.svg` or `.png`
/// ([`write_picture`]); any other extension is an error and nothing is written.
pub fn render_scene_to_file(
    scene: &ScenePicture,
    opts: &RenderOptions,
    path: &Path,
) -> Result<(), RenderError> {
    PictureFormat::from_path(path)?;
    write_picture(&scene_svg(scene, opts), path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_fill_is_stable_and_ignores_spelling() {
        assert_eq!(room_fill("LivingRoom"), room_fill("living room"));
        assert_ne!(room_fill("kitchen"), room_fill("bedroom"));
        assert_eq!(room_fill("sauna"), room_fill("Sauna"));
    }

    #[test]
    fn label_point_of_an_l_shape_is_inside() {
        // An L: the vertex mean (≈ (1.67, 1.67)) lies outside, in the missing corner.
        let l = [
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 1.0],
            [1.0, 1.0],
            [1.0, 4.0],
            [0.0, 4.0],
        ];
        let p = label_points(&l)[0];
        assert!(point_in_polygon(p, &l), "{p:?}");
        assert!(point_polygon_boundary_distance(p, &l) > 0.4);
    }

    #[test]
    fn extension_decides_the_format() {
        assert_eq!(
            PictureFormat::from_path(Path::new("a/map.PNG")).unwrap(),
            PictureFormat::Png
        );
        let e = PictureFormat::from_path(Path::new("map.jpg")).unwrap_err();
        assert!(e.to_string().contains("\"jpg\""), "{e}");
    }
}
