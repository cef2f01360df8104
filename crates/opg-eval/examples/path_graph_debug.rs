//! Path-graph tuning aid: caches each scene's map and scene graph once (the slow part of
//! `opg eval --only path_graph`), then rebuilds and scores the path graph from the cache and
//! draws per scene a picture of the traversability layers, the nodes (coloured by component)
//! and the edges.
//!
//! ```text
//! cargo run --release -p opg-eval --example path_graph_debug -- cache SET CONDITION DIR
//! cargo run --release -p opg-eval --example path_graph_debug -- score DIR [--ppm]
//! ```
//! `PG_PASSAGE_CLEARANCE` and `PG_PASSAGE_MIN_REGION` (environment) override the passage
//! settings for `score`; `--ppm` writes a picture per scene beside its cache file.
//! `score` prints, per scene, what `opg eval --only path_graph` reports (same seed 0, same
//! scorer), so the figures agree with the eval's.

use anyhow::{Context, Result, bail};
use opg_core::mapping::MapResult;
use opg_core::path_graph::{PathGraphConfig, build_path_graph_with_stats};
use opg_core::scene_graph::SceneGraph;
use opg_eval::path_graph_score::score_path_graph;
use std::io::Write;
use std::path::Path;

#[derive(serde::Serialize, serde::Deserialize)]
struct Cached {
    name: String,
    map: MapResult,
    scene: SceneGraph,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("cache") if args.len() == 4 => cache(&args[1], &args[2], Path::new(&args[3])),
        Some("score") if args.len() >= 2 => {
            score(Path::new(&args[1]), args.iter().any(|a| a == "--ppm"))
        }
        _ => bail!("usage: cache SET CONDITION DIR | score DIR [--ppm]"),
    }
}

fn cache(set: &str, condition: &str, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let sensors = opg_sim::sensors::SensorConfig::for_condition(condition)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for (name, scene) in opg_eval::scene_set(set)? {
        let run = opg_eval::run_scene_with(&name, &scene, 0, &sensors)?;
        let sg = opg_eval::path_graph_score::scene_graph_of(&run).map_err(anyhow::Error::msg)?;
        let c = Cached {
            name: name.clone(),
            map: run.map,
            scene: sg,
        };
        let f = dir.join(format!("{}.json", name.replace([':', '='], "_")));
        std::fs::write(&f, serde_json::to_vec(&c)?)?;
        eprintln!("cached {name}");
    }
    Ok(())
}

fn score(dir: &Path, ppm: bool) -> Result<()> {
    let mut files: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    // PG_PASSAGE_CLEARANCE / PG_PASSAGE_MIN_REGION override the passage settings.
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut cfg = PathGraphConfig::default();
    if let Some(v) = env("PG_PASSAGE_CLEARANCE") {
        cfg.passage_clearance_m = v;
    }
    if let Some(v) = env("PG_PASSAGE_MIN_REGION") {
        cfg.passage_min_region_m2 = v;
    }
    println!(
        "scene                       nodes edges comp  conn   cover  ratio  max    bridges passages/cells free"
    );
    let (mut one, mut all, mut conn, mut cov, mut rat) = (0, 0, 0.0, 0.0, 0.0);
    for f in files {
        let c: Cached =
            serde_json::from_slice(&std::fs::read(&f)?).with_context(|| f.display().to_string())?;
        let t0 = std::time::Instant::now();
        let (graph, stats) = build_path_graph_with_stats(&c.scene, &c.map, &cfg)?;
        let dt = t0.elapsed().as_secs_f64();
        let trav = opg_core::path_graph::build::traversability(&c.scene, &c.map, &cfg)?;
        let s = score_path_graph(&trav, &graph, &stats, 0);
        println!(
            "{:<27} {:>5} {:>5} {:>4}  {:.3}  {:.3}  {:.3}  {:.3}  {:>3}  {:>2}/{:<4} {:>6} {:.1}s {:?}",
            c.name,
            s.nodes,
            s.edges,
            s.components,
            s.connected_fraction.unwrap_or(f64::NAN),
            s.coverage.unwrap_or(f64::NAN),
            s.path_ratio.unwrap_or(f64::NAN),
            s.path_ratio_max.unwrap_or(f64::NAN),
            stats.bridge_nodes,
            stats.passages,
            stats.passage_cells,
            s.free_cells,
            dt,
            s.nodes_by_kind,
        );
        all += 1;
        one += usize::from(s.components == 1);
        conn += s.connected_fraction.unwrap_or(0.0);
        cov += s.coverage.unwrap_or(0.0);
        rat += s.path_ratio.unwrap_or(0.0);
        if ppm {
            draw(&c, &trav, &graph, &f.with_extension("ppm"))?;
        }
    }
    let n = all as f64;
    println!(
        "one component {one}/{all}; mean connected {:.3}, coverage {:.3}, path ratio {:.3}",
        conn / n,
        cov / n,
        rat / n
    );
    Ok(())
}

fn draw(
    c: &Cached,
    trav: &opg_core::path_graph::Traversability,
    graph: &opg_core::path_graph::PathGraph,
    out: &Path,
) -> Result<()> {
    let spec = trav.spec;
    let (w, h) = (spec.width, spec.height);
    let mut px = vec![[0u8; 3]; w * h];
    for i in 0..w * h {
        let (x, y) = spec.coords(i);
        let j = (h - 1 - y) * w + x;
        px[j] = if trav.passage[i] {
            [255, 230, 0]
        } else if trav.navigable[i] {
            [235, 235, 235]
        } else if trav.sight_blocked[i] {
            [0, 0, 0]
        } else if trav.is_clear(i) {
            [255, 200, 200]
        } else if trav.clearance_m[i] > 0.0 {
            [150, 150, 190]
        } else {
            [90, 60, 30]
        };
        let _ = c;
    }
    let labels = graph.component_labels();
    let palette = [
        [0, 160, 0],
        [220, 0, 0],
        [0, 0, 220],
        [220, 140, 0],
        [160, 0, 160],
        [0, 160, 160],
    ];
    let mut put = |p: [f64; 2], col: [u8; 3], r: i64| {
        if let Some((x, y)) = spec.cell_of(p[0], p[1]) {
            for dy in -r..=r {
                for dx in -r..=r {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                        px[(h - 1 - yy as usize) * w + xx as usize] = col;
                    }
                }
            }
        }
    };
    for e in &graph.edges {
        let (a, b) = (
            graph.nodes[e.a.index()].position_xy_m,
            graph.nodes[e.b.index()].position_xy_m,
        );
        let col = palette[labels[e.a.index()].min(5)];
        let k = (e.length_m / spec.resolution_m).ceil() as usize + 1;
        for t in 0..=k {
            let f = t as f64 / k as f64;
            put(
                [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
                col.map(|v| v / 2 + 100),
                0,
            );
        }
    }
    for (i, n) in graph.nodes.iter().enumerate() {
        put(n.position_xy_m, palette[labels[i].min(5)], 2);
    }
    let mut f = std::fs::File::create(out)?;
    write!(f, "P6\n{w} {h}\n255\n")?;
    for p in px {
        f.write_all(&p)?;
    }
    Ok(())
}
