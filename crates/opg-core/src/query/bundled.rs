//! The bundled phrase table (cargo feature `bundled-phrases`, on by default): real
//! all-MiniLM-L6-v2 vectors of ~320 household phrases (`data/text-embeddings/` inside this
//! crate, Apache-2.0, see its NOTICE), compiled in so that no file is looked up at run time. It
//! is the default [`TextEncoder`](super::TextEncoder)'s table and the one the simulator draws
//! its object features from.

use super::VocabularyEncoder;
use crate::embedding::PhraseTable;
use std::sync::OnceLock;

/// The raw JSON of the bundled table.
pub const MINILM_JSON: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/text-embeddings/minilm-vocab.json"
));

/// The bundled MiniLM table (parsed once per process).
pub fn minilm() -> &'static PhraseTable {
    static TABLE: OnceLock<PhraseTable> = OnceLock::new();
    TABLE.get_or_init(|| PhraseTable::from_json(MINILM_JSON).expect("the bundled table is valid"))
}

/// A [`VocabularyEncoder`] over the bundled table (shared, built once per process).
pub fn minilm_encoder() -> &'static VocabularyEncoder {
    static ENCODER: OnceLock<VocabularyEncoder> = OnceLock::new();
    ENCODER.get_or_init(|| VocabularyEncoder::new(minilm().clone()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn bundled_table_loads() {
        let t = super::minilm();
        assert_eq!(t.dim(), 384);
        assert!(t.len() > 300);
        let c = crate::feature::cosine(t.get("sofa").unwrap(), t.get("couch").unwrap());
        assert!((0.8..0.9).contains(&c), "sofa–couch cosine {c}");
    }
}
