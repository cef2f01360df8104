//! The mapper's segment input as borrowed views (design.md §4.1, §7): a segment is read where
//! it lies — in a recorded [`Segment`], in a numpy array handed over by the Python bindings, in
//! a ROS message buffer — and never copied before cleaning.

use crate::recording::Segment;

/// One segment as the mapper reads it (paper §III-A: a mask's points lifted with depth, its
/// feature, optionally the detector's label, a caption and a confidence), borrowed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentView<'a> {
    /// Points in the camera optical frame (m), `[x, y, z]` each (an `N × 3` row-major array;
    /// [`SegmentView::from_flat`] takes it as `3N` values).
    pub points_in_camera: &'a [[f32; 3]],
    /// The segment's feature (CLIP-like), of the map's dimension, finite and not zero (it
    /// is normalised before use).
    pub feature: &'a [f32],
    /// The detector's label; `None` (or empty) for a class-agnostic segmenter.
    pub label: Option<&'a str>,
    /// A caption of the crop; `None` (or empty) for none.
    pub caption: Option<&'a str>,
    /// Detection confidence in [0, 1] (the weight of the label and caption votes; values
    /// outside are clamped, a non-finite one is refused).
    pub confidence: f32,
}

/// Flat points whose length is not a multiple of 3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("flat points have {len} values, not a multiple of 3 (x, y, z per point)")]
pub struct FlatPointsError {
    /// The number of values given.
    pub len: usize,
}

impl<'a> SegmentView<'a> {
    /// A segment of `points_in_camera` and `feature`, without label or caption, confidence 1
    /// (what a class-agnostic segmenter gives).
    pub fn new(points_in_camera: &'a [[f32; 3]], feature: &'a [f32]) -> SegmentView<'a> {
        SegmentView {
            points_in_camera,
            feature,
            label: None,
            caption: None,
            confidence: 1.0,
        }
    }

    /// [`SegmentView::new`] over points given as flat `x, y, z, x, y, z, …` values (a
    /// C-contiguous `N × 3` array's buffer), read in place.
    ///
    /// # Errors
    /// [`FlatPointsError`] when the number of values is not a multiple of 3.
    pub fn from_flat(
        points_xyz: &'a [f32],
        feature: &'a [f32],
    ) -> Result<SegmentView<'a>, FlatPointsError> {
        match points_xyz.as_chunks::<3>() {
            (points, []) => Ok(SegmentView::new(points, feature)),
            _ => Err(FlatPointsError {
                len: points_xyz.len(),
            }),
        }
    }
}

impl<'a> From<&'a Segment> for SegmentView<'a> {
    /// The recorded segment's view (an empty label or caption is none; the mask's centroid and
    /// area, which the mapper does not use, are left out).
    fn from(s: &'a Segment) -> Self {
        let text = |t: &'a String| (!t.is_empty()).then_some(t.as_str());
        SegmentView {
            points_in_camera: &s.points_in_camera,
            feature: &s.feature,
            label: text(&s.label),
            caption: text(&s.caption),
            confidence: s.confidence,
        }
    }
}

/// The segments of one frame, in one of the forms they arrive in, all lent to the mapper as
/// [`SegmentView`]s.
#[derive(Clone, Copy, Debug)]
pub enum Segments<'a> {
    /// Recorded segments (a recording, the simulator).
    Recorded(&'a [Segment]),
    /// Views over buffers held elsewhere (numpy arrays, a message).
    Views(&'a [SegmentView<'a>]),
}

impl<'a> Segments<'a> {
    /// How many segments.
    pub fn len(&self) -> usize {
        match self {
            Segments::Recorded(s) => s.len(),
            Segments::Views(s) => s.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Segment `index`'s view, `None` past the end.
    pub fn get(&self, index: usize) -> Option<SegmentView<'a>> {
        match *self {
            Segments::Recorded(s) => s.get(index).map(SegmentView::from),
            Segments::Views(s) => s.get(index).copied(),
        }
    }

    /// The views, in order.
    pub fn iter(&self) -> impl Iterator<Item = SegmentView<'a>> + 'a {
        let s = *self;
        (0..s.len()).filter_map(move |i| s.get(i))
    }
}

impl<'a> From<&'a [Segment]> for Segments<'a> {
    fn from(s: &'a [Segment]) -> Self {
        Segments::Recorded(s)
    }
}

impl<'a> From<&'a [SegmentView<'a>]> for Segments<'a> {
    fn from(s: &'a [SegmentView<'a>]) -> Self {
        Segments::Views(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_points_are_read_in_place() {
        let xyz = [0.0f32, 1.0, 2.0, 3.0, 4.0, 5.0];
        let feature = [1.0f32, 0.0];
        let v = SegmentView::from_flat(&xyz, &feature).unwrap();
        assert_eq!(v.points_in_camera, &[[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]);
        assert!(std::ptr::eq(
            v.points_in_camera.as_ptr().cast::<f32>(),
            xyz.as_ptr()
        ));
        assert_eq!((v.label, v.caption, v.confidence), (None, None, 1.0));
        let e = SegmentView::from_flat(&xyz[..5], &feature).unwrap_err();
        assert_eq!(e, FlatPointsError { len: 5 });
        assert!(e.to_string().contains("5 values"), "{e}");
    }

    #[test]
    fn recorded_segments_lend_the_same_views() {
        let s = Segment {
            points_in_camera: vec![[1.0, 2.0, 3.0]],
            feature: vec![0.6, 0.8],
            label: "mug".into(),
            caption: String::new(),
            confidence: 0.7,
            mask_centroid_px: [1.0, 2.0],
            mask_area_px: 9,
        };
        let recorded = [s.clone()];
        let views = [SegmentView {
            label: Some("mug"),
            confidence: 0.7,
            ..SegmentView::new(&s.points_in_camera, &s.feature)
        }];
        let (a, b) = (Segments::from(&recorded[..]), Segments::from(&views[..]));
        assert_eq!(a.len(), 1);
        assert_eq!(a.get(0), b.get(0));
        assert_eq!(a.get(1), None);
        assert_eq!(a.iter().collect::<Vec<_>>(), b.iter().collect::<Vec<_>>());
        assert!(Segments::Views(&[]).is_empty());
    }
}
