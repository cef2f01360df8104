//! Prints `opg_retrieve::bench::localize_figures` as JSON (run with `--release`; optional
//! argument: the seed).

fn main() {
    let seed = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(7u64);
    let f = opg_retrieve::bench::localize_figures(seed);
    match serde_json::to_string_pretty(&f) {
        Ok(s) => println!("{s}"),
        Err(e) => eprintln!("cannot print the figures: {e}"),
    }
}
