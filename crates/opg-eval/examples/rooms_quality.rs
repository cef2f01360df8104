//! Room segmentation and doorways against the ground truth, per scene and per room — the
//! measurement for choosing `RoomConfig` (docs/scene-graph.md). The scores are `opg eval`'s
//! ([`opg_eval::scene_graph_score`]: cell IoU ≥ 0.5, doorways within 0.5 m, truth carried into
//! the odometry frame by the best-fit rigid transform); this tool adds which truth room is
//! merged or split and which door is missed, and keeps the mapped structure of each scene so
//! that a new segmentation is scored in seconds.
//!
//! ```text
//! cargo run --release -p opg-eval --example rooms_quality -- cache SET CONDITION DIR
//!     # simulates and maps every scene of the set (as `opg eval` does, seed 0) and writes
//!     # DIR/<scene>.json: the truth scene, the odometry fit, structure points, trajectory
//! cargo run --release -p opg-eval --example rooms_quality -- score DIR [--verbose]
//!     [--dump OUT] [--KEY VALUE ...]   # KEY: a RoomConfig field, e.g. --merge_ratio 0.7
//! ```
//! `--dump OUT` writes `OUT/<scene>.txt` (grid size, the room of every cell, truth polygons,
//! doors and predicted doorways in the grid's frame) for drawing.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use opg_core::geometry::point_in_polygon;
use opg_core::scene_graph::{
    Cell, OccupancyConfig, RoomConfig, build_occupancy, find_doorways, segment_rooms,
};
use opg_eval::scene_graph_score::{
    DOOR_RADIUS_M, MIN_OBSERVED_ROOM_M2, ROOM_IOU, Rigid2, odom_from_world,
};
use opg_sim::world::Scene;
use serde::{Deserialize, Serialize};

/// What the segmentation needs of one mapped scene.
#[derive(Serialize, Deserialize)]
struct Cached {
    name: String,
    scene: Scene,
    /// `odom_from_world` (yaw rad, translation m).
    yaw_rad: f64,
    t: [f64; 2],
    structure_points: Vec<[f32; 3]>,
    trajectory: Vec<[f64; 2]>,
}

fn file_of(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{}.json", name.replace([':', '='], "_")))
}

fn cache(set: &str, condition: &str, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let sensors = opg_sim::sensors::SensorConfig::for_condition(condition)?;
    for (name, scene) in opg_eval::scene_set(set)? {
        let run = opg_eval::run_scene_with(&name, &scene, 0, &sensors)?;
        let (fit, _) = odom_from_world(&run.frames);
        let c = Cached {
            name: name.clone(),
            scene,
            yaw_rad: fit.yaw_rad,
            t: fit.t,
            structure_points: run.map.structure_points.clone(),
            trajectory: run
                .map
                .frames
                .iter()
                .map(|f| {
                    [
                        f.world_from_base.translation[0],
                        f.world_from_base.translation[1],
                    ]
                })
                .collect(),
        };
        std::fs::write(file_of(dir, &name), serde_json::to_vec(&c)?)?;
        eprintln!("{name}: cached");
    }
    Ok(())
}

#[derive(Default)]
struct Totals {
    pred: usize,
    pred_matched: usize,
    truth: usize,
    truth_matched: usize,
    doors: usize,
    doors_found: usize,
    doorways: usize,
}

fn score(dir: &Path, cfg: &RoomConfig, verbose: bool, dump: Option<&Path>) -> Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let mut tot = Totals::default();
    println!("scene                     room_p room_r door_r   rooms p/t  doors f/t  doorways");
    for f in files {
        let c: Cached =
            serde_json::from_slice(&std::fs::read(&f)?).with_context(|| f.display().to_string())?;
        let grid = build_occupancy(
            &c.structure_points,
            &c.trajectory,
            &OccupancyConfig::default(),
        )?;
        let seg = segment_rooms(&grid, cfg);
        let doors = find_doorways(&grid, &seg, cfg.min_door_width_m);
        let fit = Rigid2 {
            yaw_rad: c.yaw_rad,
            t: c.t,
        };
        let back = fit.inverse();
        let spec = grid.spec;
        let area = spec.resolution_m * spec.resolution_m;
        let (nt, np) = (c.scene.rooms.len(), seg.rooms);
        let mut t_cells = vec![0usize; nt];
        let mut p_cells = vec![0usize; np];
        let mut inter = vec![vec![0usize; np]; nt];
        for (i, r) in seg.room_of_cell.iter().enumerate() {
            let Some(r) = r else { continue };
            let pj = r.0 as usize;
            p_cells[pj] += 1;
            let (ix, iy) = spec.coords(i);
            let w = back.apply(spec.center_m(ix, iy));
            if let Some(ti) = c
                .scene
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
        let pred_matched = (0..np)
            .filter(|&pj| (0..nt).any(|ti| observed[ti] && iou(ti, pj) >= ROOM_IOU))
            .count();
        let truth_n = observed.iter().filter(|&&o| o).count();
        let truth_matched = (0..nt)
            .filter(|&ti| observed[ti] && (0..np).any(|pj| iou(ti, pj) >= ROOM_IOU))
            .count();
        let mut lines = Vec::new();
        for ti in (0..nt).filter(|&ti| observed[ti]) {
            let best = (0..np).max_by(|&a, &b| iou(ti, a).total_cmp(&iou(ti, b)));
            if let Some(pj) = best
                && iou(ti, pj) < ROOM_IOU
            {
                let parts: Vec<String> = (0..np)
                    .filter(|&pj| inter[ti][pj] * 10 > t_cells[ti])
                    .map(|pj| format!("p{pj} {:.2}", iou(ti, pj)))
                    .collect();
                lines.push(format!(
                    "  truth room {} {:?} ({:.1} m²) unmatched: {}",
                    c.scene.rooms[ti].id,
                    c.scene.rooms[ti].room_type,
                    t_cells[ti] as f64 * area,
                    parts.join(", ")
                ));
            }
        }
        for pj in 0..np {
            if !(0..nt).any(|ti| observed[ti] && iou(ti, pj) >= ROOM_IOU) {
                let parts: Vec<String> = (0..nt)
                    .filter(|&ti| inter[ti][pj] * 10 > p_cells[pj])
                    .map(|ti| {
                        format!(
                            "t{} {:?} {:.2}",
                            c.scene.rooms[ti].id,
                            c.scene.rooms[ti].room_type,
                            iou(ti, pj)
                        )
                    })
                    .collect();
                lines.push(format!(
                    "  predicted room p{pj} ({:.1} m²) unmatched: {}",
                    p_cells[pj] as f64 * area,
                    parts.join(", ")
                ));
            }
        }
        let idx = |id: u32| c.scene.rooms.iter().position(|r| r.id == id);
        let (mut dt, mut df) = (0, 0);
        for d in &c.scene.doors {
            if !d
                .rooms
                .iter()
                .all(|&id| idx(id).is_some_and(|i| observed[i]))
            {
                continue;
            }
            dt += 1;
            let at = fit.apply(d.position);
            let near = doors
                .iter()
                .map(|g| (g.center_xy_m[0] - at[0]).hypot(g.center_xy_m[1] - at[1]))
                .fold(f64::INFINITY, f64::min);
            if near <= DOOR_RADIUS_M {
                df += 1;
            } else {
                let types: Vec<&str> = d
                    .rooms
                    .iter()
                    .filter_map(|&id| idx(id).map(|i| c.scene.rooms[i].room_type.as_str()))
                    .collect();
                lines.push(format!(
                    "  door {} {:?} width {:.2} at odom ({:.2}, {:.2}) missed: nearest doorway {:.2} m",
                    d.id,
                    types,
                    d.width_m,
                    at[0],
                    at[1],
                    near
                ));
            }
        }
        let r = |a: usize, b: usize| {
            if b == 0 {
                "    -".to_string()
            } else {
                format!("{:.3}", a as f64 / b as f64)
            }
        };
        println!(
            "{:<25} {}  {}  {}  {:>4}/{:<4}  {:>4}/{:<4}  {}",
            c.name,
            r(pred_matched, np),
            r(truth_matched, truth_n),
            r(df, dt),
            np,
            truth_n,
            df,
            dt,
            doors.len()
        );
        if verbose {
            for l in &lines {
                println!("{l}");
            }
        }
        tot.pred += np;
        tot.pred_matched += pred_matched;
        tot.truth += truth_n;
        tot.truth_matched += truth_matched;
        tot.doors += dt;
        tot.doors_found += df;
        tot.doorways += doors.len();
        if let Some(out) = dump {
            use std::fmt::Write;
            std::fs::create_dir_all(out)?;
            let mut s = String::new();
            writeln!(
                s,
                "grid {} {} {} {} {}",
                spec.width,
                spec.height,
                spec.origin_xy_m[0],
                spec.origin_xy_m[1],
                spec.resolution_m
            )?;
            let cells: Vec<String> = (0..spec.len())
                .map(|i| match seg.room_of_cell[i] {
                    Some(r) => r.0.to_string(),
                    None if grid.cells[i] == Cell::Occupied => "-2".into(),
                    None => "-1".into(),
                })
                .collect();
            writeln!(s, "cells {}", cells.join(" "))?;
            for room in &c.scene.rooms {
                let pts: Vec<String> = room
                    .polygon
                    .iter()
                    .map(|&p| {
                        let q = fit.apply(p);
                        format!("{:.3} {:.3}", q[0], q[1])
                    })
                    .collect();
                writeln!(s, "troom {} {}", room.id, pts.join(" "))?;
            }
            for d in &c.scene.doors {
                let q = fit.apply(d.position);
                writeln!(s, "tdoor {:.3} {:.3} {:.2}", q[0], q[1], d.width_m)?;
            }
            for d in &doors {
                writeln!(
                    s,
                    "pdoor {:.3} {:.3} {:.2}",
                    d.center_xy_m[0], d.center_xy_m[1], d.width_m
                )?;
            }
            std::fs::write(
                out.join(format!("{}.txt", c.name.replace([':', '='], "_"))),
                s,
            )?;
        }
    }
    let r = |a: usize, b: usize| a as f64 / b.max(1) as f64;
    println!(
        "pooled                    {:.3}  {:.3}  {:.3}  {:>4}/{:<4}  {:>4}/{:<4}  {}",
        r(tot.pred_matched, tot.pred),
        r(tot.truth_matched, tot.truth),
        r(tot.doors_found, tot.doors),
        tot.pred,
        tot.truth,
        tot.doors_found,
        tot.doors,
        tot.doorways
    );
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("cache") if args.len() == 4 => cache(&args[1], &args[2], Path::new(&args[3])),
        Some("score") if args.len() >= 2 => {
            let mut cfg = serde_json::to_value(RoomConfig::default())?;
            let (mut verbose, mut dump) = (false, None);
            let mut i = 2;
            while i < args.len() {
                match args[i].as_str() {
                    "--verbose" => verbose = true,
                    "--dump" => {
                        i += 1;
                        dump = Some(PathBuf::from(args.get(i).context("--dump needs a dir")?));
                    }
                    k if k.starts_with("--") => {
                        i += 1;
                        let v: f64 = args
                            .get(i)
                            .with_context(|| format!("{k} needs a value"))?
                            .parse()
                            .with_context(|| format!("{k}: not a number"))?;
                        cfg[&k[2..]] = serde_json::json!(v);
                    }
                    other => bail!("unknown argument {other:?}"),
                }
                i += 1;
            }
            let cfg: RoomConfig = serde_json::from_value(cfg).context("room config")?;
            score(Path::new(&args[1]), &cfg, verbose, dump.as_deref())
        }
        _ => bail!("usage: rooms_quality cache SET CONDITION DIR | score DIR [options]"),
    }
}
