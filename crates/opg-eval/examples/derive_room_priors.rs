//! Derives the room-type priors of the default room labeler and writes
//! `crates/opg-core/data/room-priors.json` (see `opg_eval::scene_graph_score::derive_room_priors`).
//!
//! ```text
//! cargo run --example derive_room_priors -p opg-eval
//! ```
//!
//! A test (`crates/opg-sim/tests/scene_graph.rs`) checks that the committed file equals what
//! this writes.

use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let priors = opg_eval::scene_graph_score::derive_room_priors()?;
    let out = root.join("crates/opg-core/data/room-priors.json");
    opg_core::atomic::write_atomic(&out, priors.to_json().as_bytes())?;
    println!(
        "wrote {} ({} room types, {} categories)",
        out.display(),
        priors.rooms.len(),
        priors.counts.len()
    );
    Ok(())
}
