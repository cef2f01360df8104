//! Derives the room-type priors of the default room labeler and writes
//! `fixtures/room-priors.json` (see `opg_sim::eval::scene_graph_score::derive_room_priors`).
//!
//! ```text
//! cargo run --example derive_room_priors -p opg-sim
//! ```
//!
//! A test (`crates/opg-sim/tests/scene_graph.rs`) checks that the committed file equals what
//! this writes.

use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let priors = opg_sim::eval::scene_graph_score::derive_room_priors(
        &root.join("fixtures/procthor/houses"),
    )?;
    let out = root.join("fixtures/room-priors.json");
    opg_core::fsutil::write_atomic(&out, priors.to_json().as_bytes())?;
    println!(
        "wrote {} ({} room types, {} categories)",
        out.display(),
        priors.rooms.len(),
        priors.counts.len()
    );
    Ok(())
}
