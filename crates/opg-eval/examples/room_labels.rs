//! Measures the default room labeler on truth objects of held-out generated worlds (apartment
//! seeds 201–260, realistic floor plans seeds 2001–2060: neither training nor evaluation
//! scenes), with every object and with 40 % of them dropped (seeded), over a grid of its κ and
//! β; then the chosen defaults on the ProcTHOR houses (evaluation scenes, never tuned on).
//!
//! ```text
//! cargo run --release --example room_labels -p opg-eval
//! ```
//!
//! docs/scene-graph.md quotes its output.

use opg_core::ids::ObjectId;
use opg_core::scene_graph::labels::PriorRoomLabeler;
use opg_core::scene_graph::{ObjectRole, RoomLabeler, SceneObject};
use opg_sim::world::Scene;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn object(id: u32, label: &str) -> SceneObject {
    SceneObject {
        id: ObjectId(id),
        label: label.into(),
        caption: String::new(),
        centroid: [0.0; 3],
        bbox_min: [0.0; 3],
        bbox_max: [0.0; 3],
        volume_m3: 0.0,
        feature: Vec::new(),
        point_count: 0,
        detection_count: 0,
        role: ObjectRole::Regular,
        room: None,
        supporters: Vec::new(),
    }
}

/// (rooms right, rooms) with each object kept with probability `keep`.
fn accuracy(l: &PriorRoomLabeler, scenes: &[Scene], keep: f64) -> (usize, usize) {
    accuracy_debug(l, scenes, keep, false)
}

fn accuracy_debug(
    l: &PriorRoomLabeler,
    scenes: &[Scene],
    keep: f64,
    debug: bool,
) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut right, mut all) = (0, 0);
    for s in scenes {
        for r in &s.rooms {
            let objs: Vec<SceneObject> = s
                .objects
                .iter()
                .filter(|o| o.room == r.id)
                .filter(|_| rng.random_bool(keep))
                .map(|o| object(o.id, &o.category))
                .collect();
            let refs: Vec<&SceneObject> = objs.iter().collect();
            let got = l
                .label_room(&refs)
                .expect("the bundled labeler never fails");
            all += 1;
            right += usize::from(got.label == r.room_type);
            if debug && got.label != r.room_type {
                let cats: Vec<&str> = objs.iter().map(|o| o.label.as_str()).collect();
                eprintln!(
                    "{} {}: {} -> {} {:?}",
                    s.name, r.id, r.room_type, got.label, cats
                );
            }
        }
    }
    (right, all)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    use opg_sim::world::generate::{GenerateConfig, generate_apartment};
    use opg_sim::world::realistic::{RealisticConfig, generate_realistic};
    let mut apartments = Vec::new();
    for seed in 201..=260 {
        apartments.push(generate_apartment(seed, &GenerateConfig::default())?);
    }
    let mut realistic = Vec::new();
    for seed in 2001..=2060 {
        realistic.push(generate_realistic(seed, &RealisticConfig::default())?);
    }
    let f = |(r, n): (usize, usize)| format!("{:.3} ({r}/{n})", r as f64 / n as f64);
    println!("margin synonym_cos | apartments all / 60 % | realistic all / 60 %");
    for margin in [0.05, 0.1, 0.2] {
        for syn in [0.5, 0.65, 0.8] {
            let mut l = PriorRoomLabeler::bundled();
            l.text_margin = margin;
            l.synonym_cos = syn;
            println!(
                "{margin:4} {syn:4} | {} / {} | {} / {}",
                f(accuracy(&l, &apartments, 1.0)),
                f(accuracy(&l, &apartments, 0.6)),
                f(accuracy(&l, &realistic, 1.0)),
                f(accuracy(&l, &realistic, 0.6)),
            );
        }
    }
    let counts_only = PriorRoomLabeler::new(PriorRoomLabeler::bundled().priors().clone());
    println!(
        "counts alone | {} / {} | {} / {}",
        f(accuracy(&counts_only, &apartments, 1.0)),
        f(accuracy(&counts_only, &apartments, 0.6)),
        f(accuracy(&counts_only, &realistic, 1.0)),
        f(accuracy(&counts_only, &realistic, 0.6)),
    );
    let l = PriorRoomLabeler::bundled();
    if std::env::var_os("ROOM_LABELS_DEBUG").is_some() {
        accuracy_debug(&l, &realistic, 1.0, true);
        accuracy_debug(&l, &apartments, 1.0, true);
    }
    let houses: Vec<Scene> = opg_sim::fixtures::procthor_houses()?
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    if std::env::var_os("ROOM_LABELS_DEBUG").is_some() {
        accuracy_debug(&l, &houses, 1.0, true);
    }
    println!(
        "counts alone on the ProcTHOR houses: all {} / 60 % {}",
        f(accuracy(&counts_only, &houses, 1.0)),
        f(accuracy(&counts_only, &houses, 0.6))
    );
    println!(
        "defaults (margin {}, synonym_cos {}) on the ProcTHOR houses: all {} / 60 % {}",
        l.text_margin,
        l.synonym_cos,
        f(accuracy(&l, &houses, 1.0)),
        f(accuracy(&l, &houses, 0.6))
    );
    Ok(())
}
