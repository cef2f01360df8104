//! The text-embedding table the simulator draws features from: real all-MiniLM-L6-v2 vectors of
//! ~320 household phrases (`fixtures/text-embeddings/`, Apache-2.0, see its NOTICE), built into
//! the binary so that no file is looked up at run time.

use opg_core::embedding::PhraseTable;
use std::sync::OnceLock;

/// The raw JSON of the bundled table.
pub const MINILM_JSON: &[u8] =
    include_bytes!("../../../fixtures/text-embeddings/minilm-vocab.json");

/// The bundled MiniLM table (parsed once).
pub fn minilm() -> &'static PhraseTable {
    static TABLE: OnceLock<PhraseTable> = OnceLock::new();
    TABLE.get_or_init(|| PhraseTable::from_json(MINILM_JSON).expect("the bundled table is valid"))
}

#[cfg(test)]
mod tests {
    #[test]
    fn bundled_table_loads() {
        let t = super::minilm();
        assert_eq!(t.dim(), 384);
        assert!(t.len() > 300);
        let c = opg_core::feature::cosine(t.get("sofa").unwrap(), t.get("couch").unwrap());
        assert!((0.8..0.9).contains(&c), "sofa–couch cosine {c}");
    }
}
