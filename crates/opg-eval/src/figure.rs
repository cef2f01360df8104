//! Figures that cannot always be computed (issue 18, item 4: "no figure that means nothing").
//!
//! A scene where a figure has no data (a graph with no edges has no path ratio; a scene with no
//! episode has no SPL) reports `null` for it and a reason in its `null_reasons` map (figure name
//! → why), and the scene is left out of that figure's mean. Every mean says how many scenes it
//! covers ([`Covered`]), so a mean over 5 of 7 scenes cannot pass for one over all 7.

use serde::Serialize;
use std::collections::BTreeMap;

/// `n / d`, or `None` when `d` is 0 (the figure has no data).
pub fn ratio(n: usize, d: usize) -> Option<f64> {
    (d > 0).then(|| n as f64 / d as f64)
}

/// The mean of a list, or `None` when it is empty.
pub fn mean_of(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Why each `null` figure of a score is `null` (figure name → reason); empty when none is.
pub type NullReasons = BTreeMap<String, String>;

/// Records `value` under `name`: when it is `None`, `reason` goes into `reasons`.
pub fn note(
    reasons: &mut NullReasons,
    name: &str,
    value: Option<f64>,
    reason: &str,
) -> Option<f64> {
    if value.is_none() {
        reasons.insert(name.to_owned(), reason.to_owned());
    }
    value
}

/// A mean over the scenes where a figure exists.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Covered {
    /// The mean over [`Covered::scenes`] scenes; `null` when no scene has the figure.
    pub mean: Option<f64>,
    /// The lowest scene's figure.
    pub min: Option<f64>,
    /// The highest scene's figure.
    pub max: Option<f64>,
    /// Scenes with the figure (the ones in the mean).
    pub scenes: usize,
    /// Scenes in the report.
    pub of: usize,
}

impl Covered {
    /// Over the scenes' values (`None`: the scene has no such figure).
    pub fn over(values: impl IntoIterator<Item = Option<f64>>) -> Self {
        let mut have = Vec::new();
        let mut of = 0;
        for v in values {
            of += 1;
            if let Some(x) = v {
                have.push(x);
            }
        }
        Self {
            mean: mean_of(&have),
            min: have.iter().copied().reduce(f64::min),
            max: have.iter().copied().reduce(f64::max),
            scenes: have.len(),
            of,
        }
    }

    /// "k of n scenes" when some scene is left out, else "".
    pub fn coverage_note(&self) -> String {
        if self.scenes == self.of {
            String::new()
        } else {
            format!("{} of {} scenes", self.scenes, self.of)
        }
    }
}

/// A figure kept as `f64` with NaN for "none" (serde_json writes NaN as `null`) as an
/// `Option`.
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A figure for a text table: three decimals, or `—` when it is `null`.
pub fn f3(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |x| format!("{x:.3}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mean_leaves_out_the_scenes_without_the_figure_and_says_so() {
        let c = Covered::over([Some(1.0), None, Some(1.2)]);
        assert_eq!(c.mean, Some(1.1));
        assert_eq!((c.min, c.max), (Some(1.0), Some(1.2)));
        assert_eq!((c.scenes, c.of), (2, 3));
        assert_eq!(c.coverage_note(), "2 of 3 scenes");
        let none = Covered::over([None, None]);
        assert_eq!(
            (none.mean, none.min, none.scenes, none.of),
            (None, None, 0, 2)
        );
        assert_eq!(ratio(1, 0), None);
        assert_eq!(ratio(1, 4), Some(0.25));
        assert_eq!(f3(None), "—");
        let mut r = NullReasons::new();
        assert_eq!(note(&mut r, "x", None, "no edges"), None);
        assert_eq!(note(&mut r, "y", Some(2.0), "unused"), Some(2.0));
        assert_eq!(r.len(), 1);
        assert_eq!(r["x"], "no edges");
    }
}
