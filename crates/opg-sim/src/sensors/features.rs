//! Features in a CLIP-like joint text/feature space (`docs/evaluation.md`, "Worlds" and
//! "Sensor-noise model"): an object's instance feature lies at a fixed cosine to its category's
//! text embedding, each observation's feature at a fixed cosine to the instance feature.

use super::{SensorError, check_range, gaussian};
use crate::world::Scene;
use opg_core::embedding::PhraseTable;
use opg_core::feature::cosine;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Household object categories that labels may be confused with and false detections are
/// drawn from, besides the scene's own categories. One name per concept (no synonym pairs), all
/// in the bundled MiniLM table.
pub const HOUSEHOLD_CATEGORIES: &[&str] = &[
    "alarm clock",
    "apple",
    "armchair",
    "backpack",
    "basket",
    "bathtub",
    "bed",
    "bench",
    "book",
    "bookshelf",
    "bottle",
    "bowl",
    "box",
    "bread",
    "cabinet",
    "candle",
    "chair",
    "clock",
    "coffee machine",
    "coffee table",
    "computer",
    "counter",
    "cup",
    "curtain",
    "cushion",
    "desk",
    "desk lamp",
    "dining table",
    "dishwasher",
    "dresser",
    "faucet",
    "floor lamp",
    "fork",
    "fridge",
    "frying pan",
    "glass",
    "house plant",
    "kettle",
    "keyboard",
    "knife",
    "laptop",
    "laundry basket",
    "microwave",
    "mirror",
    "monitor",
    "mouse",
    "mug",
    "nightstand",
    "ottoman",
    "oven",
    "painting",
    "pillow",
    "plate",
    "pot",
    "printer",
    "remote control",
    "rug",
    "shelf",
    "shower",
    "side table",
    "sink",
    "sofa",
    "speaker",
    "spoon",
    "stool",
    "stove",
    "table",
    "teddy bear",
    "television",
    "toaster",
    "toilet",
    "toilet paper",
    "towel",
    "trash can",
    "tv stand",
    "vase",
    "wardrobe",
    "washing machine",
];

/// Settings of the feature model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Lower end of cos(instance, category embedding), drawn uniformly per instance.
    pub instance_cosine_min: f64,
    /// Upper end of cos(instance, category embedding).
    pub instance_cosine_max: f64,
    /// cos(observation, instance) of every observation's feature.
    pub view_cosine: f64,
    /// A candidate at or above this cosine to a category counts as its synonym (`sofa`/`couch`)
    /// and is never its near category: confusing synonyms would be no confusion at all.
    pub synonym_cosine: f64,
    /// Whether [`HOUSEHOLD_CATEGORIES`] join the scene's categories as confusion and
    /// false-detection candidates.
    pub household_candidates: bool,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            instance_cosine_min: 0.85,
            instance_cosine_max: 0.90,
            view_cosine: 0.95,
            synonym_cosine: 0.85,
            household_candidates: true,
        }
    }
}

impl FeatureConfig {
    pub(super) fn validate(&self) -> Result<(), SensorError> {
        check_range(
            "features.instance_cosine_min",
            self.instance_cosine_min,
            -1.0,
            1.0,
        )?;
        check_range(
            "features.instance_cosine_max",
            self.instance_cosine_max,
            self.instance_cosine_min,
            1.0,
        )?;
        check_range("features.view_cosine", self.view_cosine, -1.0, 1.0)?;
        check_range("features.synonym_cosine", self.synonym_cosine, -1.0, 1.0)
    }
}

/// A candidate category: its text embedding and its near category.
#[derive(Clone, Debug)]
struct CategoryEntry {
    embedding: Vec<f32>,
    near: Option<String>,
}

/// The features of one scene, built once per scene and seed: category embeddings, one instance
/// feature per object, and the near category of each label. Read-only afterwards; per-frame
/// randomness (view features) comes from the caller's generator.
#[derive(Clone, Debug)]
pub struct FeatureModel {
    dim: usize,
    view_cosine: f64,
    /// The range cos(instance, category) is drawn from.
    instance_cosine: (f64, f64),
    categories: BTreeMap<String, CategoryEntry>,
    /// Object id → (category, instance feature, its cosine to the category embedding).
    instances: BTreeMap<u32, (String, Vec<f32>, f64)>,
    candidates: Vec<String>,
}

impl FeatureModel {
    /// Builds the features of `scene`.
    ///
    /// # Arguments
    /// `table` — phrase embeddings (e.g. [`opg_core::query::bundled::minilm`]); `cfg` — cosines; `rng` — the
    /// scene's generator (instance features are drawn in ascending object-id order).
    ///
    /// # Returns
    /// The model, or [`SensorError::UnknownCategory`] naming the first object (by id) whose
    /// category the table does not know (see [`category_embedding`]).
    ///
    /// # Complexity
    /// O(n·d + k²·d) for n objects, k candidate categories, dimension d.
    pub fn build(
        scene: &Scene,
        table: &PhraseTable,
        cfg: &FeatureConfig,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, SensorError> {
        cfg.validate()?;
        let mut objects: Vec<_> = scene.objects.iter().collect();
        objects.sort_by_key(|o| o.id);
        let mut categories = BTreeMap::new();
        for o in &objects {
            if !categories.contains_key(&o.category) {
                let e = category_embedding(table, &o.category).ok_or_else(|| {
                    SensorError::UnknownCategory {
                        object_id: o.id,
                        category: o.category.clone(),
                    }
                })?;
                categories.insert(o.category.clone(), e);
            }
        }
        if cfg.household_candidates {
            for c in HOUSEHOLD_CATEGORIES {
                if !categories.contains_key(*c)
                    && let Some(e) = category_embedding(table, c)
                {
                    categories.insert((*c).to_string(), e);
                }
            }
        }
        let near = near_categories(&categories, cfg.synonym_cosine);
        let candidates: Vec<String> = categories.keys().cloned().collect();
        let categories: BTreeMap<String, CategoryEntry> = categories
            .into_iter()
            .map(|(name, embedding)| {
                let near = near.get(&name).cloned();
                (name, CategoryEntry { embedding, near })
            })
            .collect();
        let instance_cosine = (cfg.instance_cosine_min, cfg.instance_cosine_max);
        let mut instances = BTreeMap::new();
        for o in objects {
            let base = &categories[&o.category].embedding;
            let c = draw_instance_cosine(instance_cosine, rng);
            let f = feature_at_cosine(base, c, rng);
            instances.insert(o.id, (o.category.clone(), f, c));
        }
        Ok(Self {
            dim: table.dim(),
            view_cosine: cfg.view_cosine,
            instance_cosine,
            categories,
            instances,
            candidates,
        })
    }

    /// The feature dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The text embedding of a candidate category (scene or household).
    pub fn category_embedding(&self, category: &str) -> Option<&[f32]> {
        self.categories
            .get(category)
            .map(|e| e.embedding.as_slice())
    }

    /// The instance feature of an object.
    pub fn instance_feature(&self, object_id: u32) -> Option<&[f32]> {
        self.instances.get(&object_id).map(|(_, f, _)| f.as_slice())
    }

    /// The cosine drawn for an object's instance feature (its exact cos to the category).
    pub fn instance_cosine(&self, object_id: u32) -> Option<f64> {
        self.instances.get(&object_id).map(|(_, _, c)| *c)
    }

    /// The category the model knows an object by.
    pub fn object_category(&self, object_id: u32) -> Option<&str> {
        self.instances.get(&object_id).map(|(c, _, _)| c.as_str())
    }

    /// The most similar other candidate category (label confusion goes there), `None` when
    /// there is no other candidate below the synonym cosine.
    pub fn near_category(&self, category: &str) -> Option<&str> {
        self.categories.get(category)?.near.as_deref()
    }

    /// All candidate categories (scene ∪ household), sorted.
    pub fn candidate_categories(&self) -> &[String] {
        &self.candidates
    }

    /// A fresh observation feature of an object: at the configured view cosine to its
    /// instance feature. `None` for an object the model was not built with.
    ///
    /// # Complexity
    /// O(d).
    pub fn view_feature(&self, object_id: u32, rng: &mut ChaCha8Rng) -> Option<Vec<f32>> {
        let (_, inst, _) = self.instances.get(&object_id)?;
        Some(feature_at_cosine(inst, self.view_cosine, rng))
    }

    /// A feature for a hallucinated object of `category`: a fresh instance of the category
    /// (cosine drawn like a real instance's), then a view of it.
    pub(super) fn hallucinated_feature(
        &self,
        category: &str,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f32>> {
        let base = self.category_embedding(category)?;
        let c = draw_instance_cosine(self.instance_cosine, rng);
        let inst = feature_at_cosine(base, c, rng);
        Some(feature_at_cosine(&inst, self.view_cosine, rng))
    }

    /// The label an observation reports: the object's category, or with probability
    /// `p_confusion` its near category.
    pub(super) fn observed_label(
        &self,
        category: &str,
        p_confusion: f64,
        rng: &mut ChaCha8Rng,
    ) -> String {
        match self.near_category(category) {
            Some(near) if super::chance(rng, p_confusion) => near.to_string(),
            _ => category.to_string(),
        }
    }
}

/// The text embedding of a category: the table's phrase (exact, else lower-cased with `_`/`-` as
/// spaces), else the normalised mean of the vectors of its words that the table knows.
///
/// # Returns
/// An L2-normalised vector, `None` when neither the phrase nor any of its words is known.
///
/// # Complexity
/// O(w·(log p + d)) for w words, p phrases, dimension d.
pub fn category_embedding(table: &PhraseTable, category: &str) -> Option<Vec<f32>> {
    if let Some(v) = table.get(category) {
        return Some(v.to_vec());
    }
    let cleaned: String = category
        .trim()
        .to_lowercase()
        .chars()
        .map(|c| if c == '_' || c == '-' { ' ' } else { c })
        .collect();
    let words: Vec<&str> = cleaned.split_whitespace().collect();
    if let Some(v) = table.get(&words.join(" ")) {
        return Some(v.to_vec());
    }
    let mut sum = vec![0.0f32; table.dim()];
    let mut known = 0;
    for w in words {
        if let Some(v) = table.get(w) {
            known += 1;
            sum.iter_mut().zip(v).for_each(|(s, x)| *s += x);
        }
    }
    (known > 0 && opg_core::feature::normalize(&mut sum)).then_some(sum)
}

/// A unit vector at exactly cosine `c` to the unit vector `base`: a Gaussian direction with its
/// component along `base` removed, normalised to `n⊥`, then `f = c·base + √(1−c²)·n⊥`.
///
/// # Arguments
/// `base` — unit vector (dimension ≥ 2); `c` — target cosine in [−1, 1]; `rng` — draws `d`
/// standard normals (more only in the measure-zero case that the draw is parallel to `base`).
///
/// # Returns
/// The L2-normalised `f32` vector (the cosine holds to f32 rounding, ~1e-6).
///
/// # Complexity
/// O(d).
pub fn feature_at_cosine(base: &[f32], c: f64, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let c = c.clamp(-1.0, 1.0);
    let b: Vec<f64> = base.iter().map(|x| f64::from(*x)).collect();
    let bn = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    let b: Vec<f64> = b.iter().map(|x| x / bn.max(f64::MIN_POSITIVE)).collect();
    let perp = loop {
        let mut n: Vec<f64> = (0..b.len()).map(|_| gaussian(rng)).collect();
        let along: f64 = n.iter().zip(&b).map(|(x, y)| x * y).sum();
        n.iter_mut().zip(&b).for_each(|(x, y)| *x -= along * y);
        let norm = n.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-9 || b.len() < 2 {
            break n
                .into_iter()
                .map(|x| x / norm.max(1e-300))
                .collect::<Vec<_>>();
        }
    };
    let s = (1.0 - c * c).max(0.0).sqrt();
    let mut f: Vec<f32> = b
        .iter()
        .zip(&perp)
        .map(|(x, p)| (c * x + s * p) as f32)
        .collect();
    opg_core::feature::normalize(&mut f);
    f
}

/// A cosine drawn uniformly from `[lo, hi)` (exactly `lo` when the range is empty).
fn draw_instance_cosine((lo, hi): (f64, f64), rng: &mut ChaCha8Rng) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// The near category of every candidate: the most similar other candidate below the synonym
/// cosine; ties go to the lexicographically first name (the map's order).
fn near_categories(
    categories: &BTreeMap<String, Vec<f32>>,
    synonym_cosine: f64,
) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let names: BTreeSet<&String> = categories.keys().collect();
    for (a, ea) in categories {
        let mut best: Option<(&String, f32)> = None;
        for b in &names {
            if *b == a {
                continue;
            }
            let c = cosine(ea, &categories[*b]);
            if f64::from(c) >= synonym_cosine {
                continue;
            }
            if best.is_none_or(|(_, bc)| c > bc) {
                best = Some((b, c));
            }
        }
        if let Some((b, _)) = best {
            out.insert(a.clone(), b.clone());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn exact_cosine() {
        let t = opg_core::query::bundled::minilm();
        let base = t.get("mug").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for c in [0.0, 0.5, 0.85, 0.95, 1.0] {
            let f = feature_at_cosine(base, c, &mut rng);
            assert!((cosine(&f, base) as f64 - c).abs() < 1e-5);
            let n: f32 = f.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn word_average_fallback() {
        let t = opg_core::query::bundled::minilm();
        assert_eq!(category_embedding(t, "mug").unwrap(), t.get("mug").unwrap());
        assert_eq!(
            category_embedding(t, "Dining_Table").unwrap(),
            t.get("dining table").unwrap()
        );
        let e = category_embedding(t, "red sofa").unwrap();
        assert!(cosine(&e, t.get("sofa").unwrap()) > 0.5);
        assert!(cosine(&e, t.get("red").unwrap()) > 0.5);
        assert!(category_embedding(t, "xyzzy plugh").is_none());
    }

    #[test]
    fn synonyms_are_not_near() {
        let t = opg_core::query::bundled::minilm();
        let mut m = BTreeMap::new();
        for c in ["sofa", "couch", "armchair", "mug"] {
            m.insert(c.to_string(), t.get(c).unwrap().to_vec());
        }
        let near = near_categories(&m, 0.85);
        assert_eq!(near["sofa"], "armchair");
        assert_eq!(near["couch"], "armchair");
        let near = near_categories(&m, 1.0);
        assert_eq!(near["sofa"], "couch");
    }

    #[test]
    fn household_list_is_in_the_table() {
        let t = opg_core::query::bundled::minilm();
        for c in HOUSEHOLD_CATEGORIES {
            assert!(t.get(c).is_some(), "{c}");
        }
    }
}
