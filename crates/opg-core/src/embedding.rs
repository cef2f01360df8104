//! Phrase → vector tables, such as the all-MiniLM-L6-v2 table in
//! `crates/opg-core/data/text-embeddings/minilm-vocab.json` (format: `{"model", "dim", "pooling",
//! "vectors": {phrase: [dim floats]}}`).

use std::collections::BTreeMap;

/// An error reading a phrase table.
#[derive(Debug, thiserror::Error)]
pub enum EmbeddingError {
    /// The bytes are not the expected JSON.
    #[error("phrase table: {field}: {message}")]
    Parse {
        /// Where in the document (e.g. `vectors.mug[3]`).
        field: String,
        /// What the JSON parser said.
        message: String,
    },
    /// A vector has the wrong length or a non-finite or zero value.
    #[error("phrase table: vector of {phrase:?}: {message}")]
    BadVector {
        /// The phrase whose vector is wrong.
        phrase: String,
        /// What is wrong with it.
        message: String,
    },
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    model: String,
    dim: usize,
    #[serde(default)]
    pooling: Option<String>,
    vectors: BTreeMap<String, Vec<f32>>,
}

/// A table of L2-normalised phrase embeddings, in phrase order.
#[derive(Clone, Debug)]
pub struct PhraseTable {
    model: String,
    dim: usize,
    vectors: BTreeMap<String, Vec<f32>>,
}

impl PhraseTable {
    /// Parses a table; every vector must have `dim` finite values and a non-zero norm (vectors
    /// are re-normalised, so that rounding in the file does not matter).
    pub fn from_json(bytes: &[u8]) -> Result<Self, EmbeddingError> {
        let de = &mut serde_json::Deserializer::from_slice(bytes);
        let raw: RawTable =
            serde_path_to_error::deserialize(de).map_err(|e| EmbeddingError::Parse {
                field: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        let _ = raw.pooling;
        if raw.dim == 0 || raw.dim > 65_536 {
            return Err(EmbeddingError::Parse {
                field: "dim".into(),
                message: format!("{} is not a usable dimension (1..=65536)", raw.dim),
            });
        }
        let mut vectors = BTreeMap::new();
        for (phrase, mut v) in raw.vectors {
            if v.len() != raw.dim {
                return Err(EmbeddingError::BadVector {
                    message: format!("has {} values, the table's dim is {}", v.len(), raw.dim),
                    phrase,
                });
            }
            if v.iter().any(|x| !x.is_finite()) || !crate::feature::normalize(&mut v) {
                return Err(EmbeddingError::BadVector {
                    phrase,
                    message: "is zero or not finite".into(),
                });
            }
            vectors.insert(phrase, v);
        }
        Ok(Self {
            model: raw.model,
            dim: raw.dim,
            vectors,
        })
    }

    /// The model that made the vectors.
    pub fn model(&self) -> &str {
        &self.model
    }

    /// The dimension of every vector.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The vector of a phrase, exactly as spelled in the table.
    pub fn get(&self, phrase: &str) -> Option<&[f32]> {
        self.vectors.get(phrase).map(Vec::as_slice)
    }

    /// All phrases with their vectors, in lexicographic order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &[f32])> {
        self.vectors.iter().map(|(k, v)| (k.as_str(), v.as_slice()))
    }

    /// How many phrases the table has.
    pub fn len(&self) -> usize {
        self.vectors.len()
    }

    /// Whether the table has no phrases.
    pub fn is_empty(&self) -> bool {
        self.vectors.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_dimension() {
        let e = PhraseTable::from_json(br#"{"model":"m","dim":2,"vectors":{"a":[1,0],"b":[1]}}"#)
            .unwrap_err();
        assert!(
            e.to_string().contains("\"b\"") && e.to_string().contains("1 values"),
            "{e}"
        );
    }

    #[test]
    fn normalises() {
        let t = PhraseTable::from_json(br#"{"model":"m","dim":2,"vectors":{"a":[3,4]}}"#).unwrap();
        assert_eq!(t.get("a").unwrap(), &[0.6, 0.8]);
    }
}
