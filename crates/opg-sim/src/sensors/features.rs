//! Features in a CLIP-like joint text/feature space (`docs/evaluation.md`, "Worlds" and
//! "Sensor-noise model"): an object's instance feature lies at a fixed cosine to its category's
//! text embedding, each observation's feature at a fixed cosine to the instance feature.
//!
//! The realistic condition ([`ClipLikeFeatures`]) builds image features the way CLIP-style
//! models place them instead: low cosine to the own category's text embedding, only slightly
//! more than to the nearest other category, and high cosine between views of one object, with a
//! shared "modality gap" direction that carries most of every image feature.

use super::{SensorError, check_probability, check_range, gaussian};
use crate::world::Scene;
use opg_core::embedding::PhraseTable;
use opg_core::feature::cosine;
use rand::{RngExt, SeedableRng};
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
    ///
    /// These three cosines are not used when `clip_like` is set: it places features itself.
    pub view_cosine: f64,
    /// A candidate at or above this cosine to a category counts as its synonym (`sofa`/`couch`)
    /// and is never its near category: confusing synonyms would be no confusion at all.
    pub synonym_cosine: f64,
    /// Whether [`HOUSEHOLD_CATEGORIES`] join the scene's categories as confusion and
    /// false-detection candidates.
    pub household_candidates: bool,
    /// A confused label goes to one of this many nearest candidates (by text-embedding cosine,
    /// synonyms excluded), uniformly; 1 (standard) is the single near category.
    #[serde(skip_serializing_if = "is_one")]
    pub confusion_neighbours: usize,
    /// CLIP-like image features (realistic condition); `None` (standard) keeps the instance and
    /// view cosines above.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip_like: Option<ClipLikeFeatures>,
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// Image features placed as a CLIP-style model places them (`docs/perception.md`).
///
/// A view's feature is `f = a·t_c + b·t_n + c·g + d·ε_i + e·ε_v`: `t_c` the category's text
/// embedding, `t_n` its near category's, `g` a fixed unit "modality gap" direction shared by all
/// image features, `ε_i` a unit direction per instance, `ε_v` a fresh unit direction per view.
/// `g`, `ε_i` and `ε_v` are orthogonal to every candidate category's text embedding and to each
/// other, so `|f| = 1` and the text cosines are exact: per instance a target
/// `cos(f, t_c) = C` and margin `C − cos(f, t_n) = G` are drawn, and `a`, `b` solve
/// `a + b·s = C`, `a·s + b = C − G` (`s = cos(t_c, t_n)`); then `d² = instance_noise`,
/// `e² = view_noise` and `c² = 1 − |a·t_c + b·t_n|² − d² − e²`. Two views of one instance meet
/// at cosine ≈ `1 − e²`, two instances of one category at ≈ `1 − d² − e²`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClipLikeFeatures {
    /// Lower end of cos(image feature, own category text), drawn uniformly per instance.
    pub text_cosine_min: f64,
    /// Upper end of cos(image feature, own category text).
    pub text_cosine_max: f64,
    /// Lower end of cos(own text) − cos(near category text), drawn uniformly per instance.
    pub margin_min: f64,
    /// Upper end of the margin.
    pub margin_max: f64,
    /// Share of the squared norm given to the instance's own direction `ε_i` (`d²`).
    pub instance_noise: f64,
    /// Share of the squared norm given to each view's direction `ε_v` (`e²`): views of one
    /// instance meet at cosine ≈ `1 − view_noise`.
    pub view_noise: f64,
    /// Seed of the modality-gap direction `g` (a property of the model, not of the scene).
    pub gap_seed: u64,
}

impl Default for ClipLikeFeatures {
    fn default() -> Self {
        Self {
            text_cosine_min: 0.26,
            text_cosine_max: 0.31,
            margin_min: 0.015,
            margin_max: 0.045,
            instance_noise: 0.12,
            view_noise: 0.15,
            gap_seed: 0x6d6f_6461_6c67_6170,
        }
    }
}

impl ClipLikeFeatures {
    fn validate(&self) -> Result<(), SensorError> {
        check_range(
            "features.clip_like.text_cosine_min",
            self.text_cosine_min,
            0.0,
            0.6,
        )?;
        check_range(
            "features.clip_like.text_cosine_max",
            self.text_cosine_max,
            self.text_cosine_min,
            0.6,
        )?;
        check_range(
            "features.clip_like.margin_min",
            self.margin_min,
            0.0,
            self.text_cosine_min,
        )?;
        check_range(
            "features.clip_like.margin_max",
            self.margin_max,
            self.margin_min,
            self.text_cosine_min,
        )?;
        check_probability("features.clip_like.instance_noise", self.instance_noise)?;
        check_probability("features.clip_like.view_noise", self.view_noise)?;
        if self.instance_noise + self.view_noise > 0.5 {
            return Err(super::invalid(
                "features.clip_like.view_noise",
                format!(
                    "instance_noise + view_noise is {}; must be at most 0.5 (the rest carries the \
                     text and gap directions)",
                    self.instance_noise + self.view_noise
                ),
            ));
        }
        Ok(())
    }
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            instance_cosine_min: 0.85,
            instance_cosine_max: 0.90,
            view_cosine: 0.95,
            synonym_cosine: 0.85,
            household_candidates: true,
            confusion_neighbours: 1,
            clip_like: None,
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
        check_range("features.synonym_cosine", self.synonym_cosine, -1.0, 1.0)?;
        if !(1..=32).contains(&self.confusion_neighbours) {
            return Err(super::invalid(
                "features.confusion_neighbours",
                format!("is {}; must be in 1..=32", self.confusion_neighbours),
            ));
        }
        self.clip_like.as_ref().map_or(Ok(()), |c| c.validate())
    }
}

/// A candidate category: its text embedding and its near category.
#[derive(Clone, Debug)]
struct CategoryEntry {
    embedding: Vec<f32>,
    /// The nearest other candidates, nearest first (at most `confusion_neighbours`).
    near: Vec<String>,
}

/// The fixed directions of the CLIP-like model of one scene.
#[derive(Clone, Debug)]
struct ClipState {
    cfg: ClipLikeFeatures,
    /// An orthonormal basis of the span of the candidate categories' text embeddings.
    text_basis: Vec<Vec<f64>>,
    /// The unit modality-gap direction, orthogonal to `text_basis`.
    gap: Vec<f64>,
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
    /// The CLIP-like model (realistic condition).
    clip: Option<ClipState>,
    /// CLIP-like model: object id → the unit part of its instance feature off the text span
    /// (views are drawn orthogonal to it).
    off_text: BTreeMap<u32, Vec<f64>>,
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
        let near = near_categories(&categories, cfg.synonym_cosine, cfg.confusion_neighbours);
        let clip = cfg
            .clip_like
            .as_ref()
            .map(|c| ClipState::new(c, &categories, table.dim()));
        let candidates: Vec<String> = categories.keys().cloned().collect();
        let categories: BTreeMap<String, CategoryEntry> = categories
            .into_iter()
            .map(|(name, embedding)| {
                let near = near.get(&name).cloned().unwrap_or_default();
                (name, CategoryEntry { embedding, near })
            })
            .collect();
        let instance_cosine = (cfg.instance_cosine_min, cfg.instance_cosine_max);
        let mut instances = BTreeMap::new();
        let mut model = Self {
            dim: table.dim(),
            view_cosine: cfg.view_cosine,
            instance_cosine,
            categories,
            instances: BTreeMap::new(),
            candidates,
            clip,
            off_text: BTreeMap::new(),
        };
        let mut off_text = BTreeMap::new();
        for o in objects {
            // Every scene category has an entry (inserted above); this only keeps the build
            // from panicking if that ever changes.
            let (f, c, off) = model.draw_instance(&o.category, rng).ok_or_else(|| {
                SensorError::UnknownCategory {
                    object_id: o.id,
                    category: o.category.clone(),
                }
            })?;
            instances.insert(o.id, (o.category.clone(), f, c));
            if let Some(off) = off {
                off_text.insert(o.id, off);
            }
        }
        model.instances = instances;
        model.off_text = off_text;
        Ok(model)
    }

    /// A fresh instance feature of `category`, its cosine to the category's text embedding and
    /// (CLIP-like model) its unit part off the text span.
    fn draw_instance(&self, category: &str, rng: &mut ChaCha8Rng) -> Option<Instance> {
        let entry = self.categories.get(category)?;
        let Some(clip) = &self.clip else {
            let c = draw_instance_cosine(self.instance_cosine, rng);
            return Some((feature_at_cosine(&entry.embedding, c, rng), c, None));
        };
        let near = entry
            .near
            .first()
            .and_then(|n| self.categories.get(n))
            .map(|e| e.embedding.as_slice());
        Some(clip.instance(&entry.embedding, near, rng))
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
        self.categories
            .get(category)?
            .near
            .first()
            .map(String::as_str)
    }

    /// The nearest other candidates of a category, nearest first, as many as
    /// `FeatureConfig::confusion_neighbours` (synonyms excluded).
    pub fn near_categories(&self, category: &str) -> &[String] {
        self.categories
            .get(category)
            .map_or(&[], |e| e.near.as_slice())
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
        let off = self.off_text.get(&object_id).map(Vec::as_slice);
        Some(self.view_of(inst, off, rng))
    }

    /// A view of an instance feature (`off`: its unit part off the text span, CLIP-like model).
    fn view_of(&self, inst: &[f32], off: Option<&[f64]>, rng: &mut ChaCha8Rng) -> Vec<f32> {
        match (&self.clip, off) {
            (Some(clip), Some(off)) => clip.view(inst, off, rng),
            _ => feature_at_cosine(inst, self.view_cosine, rng),
        }
    }

    /// A feature for a hallucinated object of `category`: a fresh instance of the category
    /// (cosine drawn like a real instance's), then a view of it.
    pub(super) fn hallucinated_feature(
        &self,
        category: &str,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f32>> {
        let (inst, _, off) = self.draw_instance(category, rng)?;
        Some(self.view_of(&inst, off.as_deref(), rng))
    }

    /// The label an observation reports: the object's category, or with probability
    /// `p_confusion` one of its near categories (uniformly; the single near category in the
    /// standard condition, which draws nothing more).
    pub(super) fn observed_label(
        &self,
        category: &str,
        p_confusion: f64,
        rng: &mut ChaCha8Rng,
    ) -> String {
        let near = self.near_categories(category);
        match near {
            [] => category.to_string(),
            [one] => {
                if super::chance(rng, p_confusion) {
                    one.clone()
                } else {
                    category.to_string()
                }
            }
            many => {
                if super::chance(rng, p_confusion) {
                    many[rng.random_range(0..many.len())].clone()
                } else {
                    category.to_string()
                }
            }
        }
    }
}

impl ClipState {
    /// The text basis of the candidate categories and the gap direction orthogonal to it.
    ///
    /// # Complexity
    /// O(k²·d) for k candidates of dimension d (Gram–Schmidt).
    fn new(cfg: &ClipLikeFeatures, categories: &BTreeMap<String, Vec<f32>>, dim: usize) -> Self {
        let mut text_basis: Vec<Vec<f64>> = Vec::new();
        for e in categories.values() {
            let mut v: Vec<f64> = e.iter().map(|x| f64::from(*x)).collect();
            // Twice, for numerical orthogonality (classical Gram–Schmidt, reorthogonalised).
            for _ in 0..2 {
                project_off(&mut v, &text_basis);
            }
            if unit(&mut v) > 1e-6 {
                text_basis.push(v);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.gap_seed);
        let gap = orthogonal_direction(dim, &text_basis, &[], &mut rng);
        Self {
            cfg: cfg.clone(),
            text_basis,
            gap,
        }
    }

    /// An instance: its mean direction (`a·t_c + b·t_n + c·g + d·ε_i`, normalised), that
    /// direction's cosine to `t_c`, and the unit direction of `c·g + d·ε_i`.
    fn instance(&self, t_c: &[f32], t_n: Option<&[f32]>, rng: &mut ChaCha8Rng) -> Instance {
        let k = &self.cfg;
        let text = draw_instance_cosine((k.text_cosine_min, k.text_cosine_max), rng);
        let margin = draw_instance_cosine((k.margin_min, k.margin_max), rng);
        let t_c: Vec<f64> = t_c.iter().map(|x| f64::from(*x)).collect();
        let t_n: Option<Vec<f64>> = t_n.map(|t| t.iter().map(|x| f64::from(*x)).collect());
        let (a, b, s) = match &t_n {
            Some(t_n) => {
                let s = dot(&t_c, t_n).clamp(-0.999, 0.999);
                let near = text - margin;
                let det = 1.0 - s * s;
                ((text - s * near) / det, (near - s * text) / det, s)
            }
            None => (text, 0.0, 0.0),
        };
        let text_sq = a * a + b * b + 2.0 * a * b * s;
        let d_sq = k.instance_noise;
        let c_sq = (1.0 - text_sq - d_sq - k.view_noise).max(0.0);
        let eps = orthogonal_direction(t_c.len(), &self.text_basis, &[&self.gap], rng);
        let (c, d) = (c_sq.sqrt(), d_sq.sqrt());
        let mut m: Vec<f64> = (0..t_c.len())
            .map(|i| {
                a * t_c[i] + t_n.as_ref().map_or(0.0, |t| b * t[i]) + c * self.gap[i] + d * eps[i]
            })
            .collect();
        let norm = unit(&mut m);
        let f: Vec<f32> = m.iter().map(|x| *x as f32).collect();
        // g ⊥ ε_i, both unit: |c·g + d·ε_i| = √(c² + d²).
        let off_norm = (c_sq + d_sq).sqrt();
        let off: Vec<f64> = if off_norm > 0.0 {
            (0..t_c.len())
                .map(|i| (c * self.gap[i] + d * eps[i]) / off_norm)
                .collect()
        } else {
            self.gap.clone()
        };
        (f, text / norm.max(f64::MIN_POSITIVE), Some(off))
    }

    /// A view of an instance with mean direction `inst`: `√(1−e²)·inst + e·ε_v`, `ε_v` orthogonal
    /// to the text basis and to `off`, the unit part of `inst` off the text span (so to `inst`).
    fn view(&self, inst: &[f32], off: &[f64], rng: &mut ChaCha8Rng) -> Vec<f32> {
        let m: Vec<f64> = inst.iter().map(|x| f64::from(*x)).collect();
        let eps = orthogonal_direction(m.len(), &self.text_basis, &[off], rng);
        let e = self.cfg.view_noise.sqrt();
        let keep = (1.0 - self.cfg.view_noise).sqrt();
        let mut f: Vec<f32> = m
            .iter()
            .zip(&eps)
            .map(|(x, y)| (keep * x + e * y) as f32)
            .collect();
        opg_core::feature::normalize(&mut f);
        f
    }
}

/// A drawn instance: its feature, its cosine to the category's text embedding and (CLIP-like
/// model) the unit part of the feature off the text span.
type Instance = (Vec<f32>, f64, Option<Vec<f64>>);

/// The dot product of `a` and `b` (over the shorter length).
///
/// Four partial sums over interleaved elements, added at the end: the products do not wait on
/// one running sum in the CLIP-like views' Gram–Schmidt (about a hundred of these per view,
/// the simulator's hottest loop in the realistic condition). The order is fixed, so the result
/// does not depend on the thread count.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0f64; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let tail: f64 = ar.iter().zip(br).map(|(x, y)| x * y).sum();
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// Normalises `v` in place; returns its former norm.
fn unit(v: &mut [f64]) -> f64 {
    let n = dot(v, v).sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    }
    n
}

/// Removes from `v` its components along the orthonormal `basis`.
fn project_off(v: &mut [f64], basis: &[Vec<f64>]) {
    for q in basis {
        let along = dot(v, q);
        v.iter_mut().zip(q).for_each(|(x, y)| *x -= along * y);
    }
}

/// A random unit direction orthogonal to the orthonormal `basis` and to the unit vectors
/// `extra` (which are orthogonal to `basis`): a Gaussian draw with those components removed.
fn orthogonal_direction(
    dim: usize,
    basis: &[Vec<f64>],
    extra: &[&[f64]],
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    loop {
        let mut v: Vec<f64> = (0..dim).map(|_| gaussian(rng)).collect();
        // One pass: `basis` is orthonormal to rounding (built with reorthogonalisation), and
        // `extra` is orthogonal to it.
        project_off(&mut v, basis);
        for e in extra {
            let along = dot(&v, e);
            v.iter_mut()
                .zip(e.iter())
                .for_each(|(x, y)| *x -= along * y);
        }
        if unit(&mut v) > 1e-6 {
            return v;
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

/// The near categories of every candidate: the `k` most similar other candidates below the
/// synonym cosine, nearest first; ties go to the lexicographically first name (the map's order).
fn near_categories(
    categories: &BTreeMap<String, Vec<f32>>,
    synonym_cosine: f64,
    k: usize,
) -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    let names: BTreeSet<&String> = categories.keys().collect();
    for (a, ea) in categories {
        let mut near: Vec<(&String, f32)> = names
            .iter()
            .filter(|b| **b != a)
            .map(|b| (*b, cosine(ea, &categories[*b])))
            .filter(|(_, c)| f64::from(*c) < synonym_cosine)
            .collect();
        // Stable: equal cosines keep the names' order.
        near.sort_by(|x, y| y.1.total_cmp(&x.1));
        if !near.is_empty() {
            out.insert(
                a.clone(),
                near.into_iter().take(k).map(|(b, _)| b.clone()).collect(),
            );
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
        let near = near_categories(&m, 0.85, 1);
        assert_eq!(near["sofa"], ["armchair"]);
        assert_eq!(near["couch"], ["armchair"]);
        let near = near_categories(&m, 1.0, 2);
        assert_eq!(near["sofa"], ["couch", "armchair"]);
    }

    #[test]
    fn household_list_is_in_the_table() {
        let t = opg_core::query::bundled::minilm();
        for c in HOUSEHOLD_CATEGORIES {
            assert!(t.get(c).is_some(), "{c}");
        }
    }
}
