//! Pictures of a hand-built scene: labels present, well-formed SVG, PNG of the right size with
//! room fills and dark walls where they should be, byte-identical reruns, bad extensions
//! rejected.

use opg_sim::world::{Door, Object, Relation, Room, Scene, Support, Wall};
use opg_viz::{RenderError, RenderOptions, parse_svg, render_scene_to_file, scene_svg};
use opg_viz::{room_fill, svg_to_png};
use resvg::tiny_skia::Pixmap;

const WALL_T: f64 = 0.12;

/// Kitchen [0,4]×[0,3], living room [4,9]×[0,3] and an L-shaped bedroom over both, with a door
/// between kitchen and living room at (4, 1.5); a table with a mug on it and a shelf with a
/// book inside in the living room; a sofa (a floor object nothing rests on) in the bedroom.
fn scene() -> Scene {
    let mut s = Scene::new("test flat", "hand-built");
    s.rooms = vec![
        Room {
            id: 0,
            room_type: "kitchen".into(),
            polygon: vec![[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]],
        },
        Room {
            id: 1,
            room_type: "living room".into(),
            polygon: vec![[4.0, 0.0], [9.0, 0.0], [9.0, 3.0], [4.0, 3.0]],
        },
        Room {
            id: 2,
            room_type: "bedroom".into(),
            polygon: vec![
                [0.0, 3.0],
                [9.0, 3.0],
                [9.0, 5.0],
                [3.0, 5.0],
                [3.0, 7.0],
                [0.0, 7.0],
            ],
        },
    ];
    let seg = |id: u32, a: [f64; 2], b: [f64; 2]| Wall {
        id,
        start: a,
        end: b,
        thickness_m: WALL_T,
    };
    s.walls = vec![
        seg(0, [0.0, 0.0], [9.0, 0.0]),
        seg(1, [9.0, 0.0], [9.0, 5.0]),
        seg(2, [9.0, 5.0], [3.0, 5.0]),
        seg(3, [3.0, 5.0], [3.0, 7.0]),
        seg(4, [3.0, 7.0], [0.0, 7.0]),
        seg(5, [0.0, 7.0], [0.0, 0.0]),
        // Kitchen | living room, with a 0.9 m door gap from y = 1.05 to 1.95.
        seg(6, [4.0, 0.0], [4.0, 1.05]),
        seg(7, [4.0, 1.95], [4.0, 3.0]),
        // Ground floor | bedroom, with a gap at x = 6.5..7.4 (no door record: just open).
        seg(8, [0.0, 3.0], [6.5, 3.0]),
        seg(9, [7.4, 3.0], [9.0, 3.0]),
    ];
    s.doors = vec![Door {
        id: 0,
        position: [4.0, 1.5],
        width_m: 0.9,
        rooms: vec![0, 1],
    }];
    let obj = |id: u32,
               category: &str,
               center: [f64; 3],
               size: [f64; 3],
               yaw_rad: f64,
               room: u32,
               support: Option<Support>| Object {
        id,
        category: category.into(),
        caption: format!("a {category}"),
        center,
        size,
        yaw_rad,
        room,
        support,
    };
    s.objects = vec![
        obj(
            0,
            "dining table",
            [6.0, 1.0, 0.375],
            [1.4, 0.8, 0.75],
            0.3,
            1,
            None,
        ),
        obj(
            1,
            "mug",
            [6.2, 1.1, 0.8],
            [0.08, 0.08, 0.1],
            0.0,
            1,
            Some(Support {
                parent: 0,
                relation: Relation::On,
            }),
        ),
        obj(
            2,
            "bookshelf",
            [8.6, 2.2, 0.9],
            [0.35, 1.2, 1.8],
            0.0,
            1,
            None,
        ),
        obj(
            3,
            "book",
            [8.6, 2.2, 1.0],
            [0.15, 0.22, 0.03],
            0.0,
            1,
            Some(Support {
                parent: 2,
                relation: Relation::Inside,
            }),
        ),
        obj(4, "sofa", [1.5, 6.3, 0.4], [2.0, 0.9, 0.8], 0.0, 2, None),
    ];
    s.validate().expect("the test scene is valid");
    s
}

fn pixel(p: &Pixmap, xy: [f64; 2]) -> (u8, u8, u8) {
    let c = p
        .pixel(xy[0].round() as u32, xy[1].round() as u32)
        .expect("pixel inside the picture");
    (c.red(), c.green(), c.blue())
}

/// The pixel of a world point: a mirror of the scene layout (margin 24 px, title band 34 px,
/// bounds = rooms padded by half a wall, scale fitted to the width, y flipped).
fn world_to_px(width_px: u32) -> impl Fn([f64; 2]) -> [f64; 2] {
    let (x0, y1) = (-WALL_T / 2.0, 7.0 + WALL_T / 2.0);
    let span_x = 9.0 + WALL_T;
    let ppm = (f64::from(width_px) - 48.0) / span_x;
    move |p| [24.0 + (p[0] - x0) * ppm, 24.0 + 34.0 + (y1 - p[1]) * ppm]
}

/// The map's label layer (not the legend, which names room types too).
fn labels_layer(svg: &str) -> &str {
    let start = svg.find(r#"<g id="labels">"#).expect("a label layer");
    let len = svg[start..].find("</g>").expect("closed");
    &svg[start..start + len]
}

#[test]
fn svg_has_every_label_and_is_well_formed() {
    let s = scene();
    let svg = scene_svg(&s.picture(), &RenderOptions::default());
    let labels = labels_layer(&svg);
    for label in ["kitchen", "living room", "bedroom"] {
        assert!(
            labels.contains(&format!(">{label}</text>")),
            "no room label {label}"
        );
    }
    for label in ["dining table", "bookshelf", "sofa"] {
        assert!(
            labels.contains(&format!(">{label}</text>")),
            "no supporter label {label}"
        );
    }
    for label in ["mug", "book"] {
        assert!(
            labels.contains(&format!(">{label}</text>")),
            "no object label {label}"
        );
    }
    assert!(svg.contains(">test flat</text>"), "no title");
    assert!(svg.contains(">1 m</text>"), "no 1 m scale bar");
    assert!(svg.contains(r#"font-family="DejaVu Sans""#));
    let tree = parse_svg(&svg).expect("well-formed SVG");
    assert_eq!(tree.size().width(), 1400.0);
    // Also parses with usvg's plain defaults (no custom options needed).
    resvg::usvg::Tree::from_str(&svg, &resvg::usvg::Options::default()).expect("well-formed");

    // Without labels, no room text at all.
    let bare = scene_svg(
        &s.picture(),
        &RenderOptions {
            labels: false,
            ..RenderOptions::default()
        },
    );
    assert!(!labels_layer(&bare).contains("<text"));
    assert!(
        bare.contains(">kitchen</text>"),
        "the legend still names the room types"
    );
}

#[test]
fn png_has_size_fills_and_walls() {
    let s = scene();
    let opts = RenderOptions {
        width_px: 1000,
        ..RenderOptions::default()
    };
    let svg = scene_svg(&s.picture(), &opts);
    let png = svg_to_png(&svg).expect("rasterises");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let pix = Pixmap::decode_png(&png).expect("decodes");
    let tree = parse_svg(&svg).unwrap();
    assert_eq!(pix.width(), 1000);
    assert_eq!(pix.height(), tree.size().height().ceil() as u32);

    let to_px = world_to_px(1000);
    // Room interiors, away from labels, furniture and markers.
    for (xy, ty) in [
        ([0.6, 0.5], "kitchen"),
        ([4.6, 0.5], "living room"),
        ([8.0, 4.5], "bedroom"),
        ([0.6, 4.0], "bedroom"),
    ] {
        let f = room_fill(ty);
        assert_eq!(pixel(&pix, to_px(xy)), (f.0, f.1, f.2), "{ty} at {xy:?}");
    }
    // On walls: the outer wall, the partition, and a corner.
    for xy in [[2.0, 0.0], [4.0, 0.5], [9.0, 2.5], [3.0, 6.0], [0.0, 7.0]] {
        let (r, g, b) = pixel(&pix, to_px(xy));
        assert!(
            r < 80 && g < 80 && b < 80,
            "wall at {xy:?} is ({r},{g},{b})"
        );
    }
    // The door gap is not wall-dark at its centre line beyond the door marker: the marker is
    // orange (red high, blue low).
    let (r, _g, b) = pixel(&pix, to_px([4.0, 1.5]));
    assert!(r > 200 && b < 100, "door marker at the gap is ({r},_,{b})");
    // The open gap without a door record shows floor, not wall.
    let (r, g, b) = pixel(&pix, to_px([6.95, 3.0]));
    assert!(
        r > 100 && g > 100 && b > 100,
        "open gap is dark ({r},{g},{b})"
    );
}

#[test]
fn same_input_gives_identical_bytes() {
    let s = scene();
    let opts = RenderOptions {
        trajectory: Some(vec![[1.0, 1.0], [3.5, 1.5], [6.0, 2.2], [7.0, 4.0]]),
        title: Some("determinism & <escaping>".into()),
        ..RenderOptions::default()
    };
    let a = scene_svg(&s.picture(), &opts);
    let b = scene_svg(&s.clone().picture(), &opts.clone());
    assert_eq!(a, b);
    assert!(a.contains("determinism &amp; &lt;escaping&gt;"));
    assert_eq!(svg_to_png(&a).unwrap(), svg_to_png(&b).unwrap());

    let dir = tempfile::tempdir().unwrap();
    let (p1, p2) = (dir.path().join("a.png"), dir.path().join("b.png"));
    render_scene_to_file(&s.picture(), &opts, &p1).unwrap();
    render_scene_to_file(&s.picture(), &opts, &p2).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let svg_path = dir.path().join("a.svg");
    render_scene_to_file(&s.picture(), &opts, &svg_path).unwrap();
    assert_eq!(std::fs::read_to_string(&svg_path).unwrap(), a);
}

#[test]
fn unknown_extension_is_rejected_and_nothing_written() {
    let s = scene();
    let dir = tempfile::tempdir().unwrap();
    for name in ["map.jpg", "map"] {
        let p = dir.path().join(name);
        let e = render_scene_to_file(&s.picture(), &RenderOptions::default(), &p).unwrap_err();
        assert!(
            matches!(e, RenderError::UnknownExtension { .. }),
            "{name}: {e}"
        );
        assert!(e.to_string().contains(name), "{e}");
        assert!(!p.exists());
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn broken_svg_is_an_error_not_a_panic() {
    assert!(matches!(svg_to_png("<svg"), Err(RenderError::Svg(_))));
    assert!(matches!(svg_to_png(""), Err(RenderError::Svg(_))));
}

/// Writes the test picture to `$OPG_RENDER_PREVIEW` (a folder) for a person to look at.
#[test]
fn preview_when_asked() {
    let Some(dir) = std::env::var_os("OPG_RENDER_PREVIEW") else {
        return;
    };
    let opts = RenderOptions {
        trajectory: Some(vec![
            [1.0, 1.0],
            [3.5, 1.5],
            [6.0, 2.2],
            [7.0, 4.0],
            [2.0, 5.5],
        ]),
        ..RenderOptions::default()
    };
    let dir = std::path::PathBuf::from(dir);
    let mut s = scene();
    render_scene_to_file(&s.picture(), &opts, &dir.join("render-test.png")).unwrap();
    render_scene_to_file(&s.picture(), &opts, &dir.join("render-test.svg")).unwrap();
    // A cluttered table: labels that would pile up are dropped.
    for (k, cat) in ["plate", "fork", "knife", "glass", "bowl", "apple", "napkin"]
        .iter()
        .enumerate()
    {
        let id = 10 + k as u32;
        let kf = k as f64;
        s.objects.push(Object {
            id,
            category: (*cat).into(),
            caption: format!("a {cat}"),
            center: [5.7 + 0.1 * kf, 0.9 + 0.04 * kf, 0.8],
            size: [0.1, 0.1, 0.05],
            yaw_rad: 0.0,
            room: 1,
            support: Some(Support {
                parent: 0,
                relation: Relation::On,
            }),
        });
    }
    let small = RenderOptions {
        width_px: 700,
        ..opts
    };
    render_scene_to_file(&s.picture(), &small, &dir.join("render-clutter.png")).unwrap();
}
