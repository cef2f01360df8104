//! The one error type of the crate.

use opg_core::observation::ObservationError;

/// What went wrong building, storing or matching descriptors. Each variant names the field or
/// the shapes involved and how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RetrieveError {
    /// The keypoints (or the observation) are invalid: empty, a feature of the wrong dimension,
    /// a value out of range. The inner error names the keypoint.
    #[error("invalid observation: {0}")]
    Observation(#[from] ObservationError),
    /// A configuration value is out of its range.
    #[error("descriptor configuration: {field} = {value} {problem}")]
    Config {
        /// The field (`bins`, `dim`, …).
        field: &'static str,
        /// Its value, as text.
        value: String,
        /// What it must be instead.
        problem: &'static str,
    },
    /// The projection was made for another configuration than the one passed with it.
    #[error(
        "the projection (dim {projection_dim}, seed {projection_seed}) was not made from this \
         configuration (dim {config_dim}, seed {config_seed}); build it with Projection::new from \
         the same DescriptorConfig"
    )]
    ProjectionMismatch {
        /// The projection's output dimension.
        projection_dim: usize,
        /// The projection's seed.
        projection_seed: u64,
        /// The configuration's `dim`.
        config_dim: usize,
        /// The configuration's `projection_seed`.
        config_seed: u64,
    },
    /// Every keypoint had zero weight or a feature that projects to zero, so the descriptor has
    /// no direction.
    #[error(
        "all {keypoints} keypoints have zero weight (confidence 0 with confidence weighting, or a \
         zero feature); a descriptor needs at least one keypoint that counts"
    )]
    Degenerate {
        /// How many keypoints there were.
        keypoints: usize,
    },
    /// Raw descriptor values that do not make a descriptor (a corrupt or mismatched graph file).
    #[error("raw descriptor ({bins} bins × {dim} dims, {len} values): {problem}")]
    Raw {
        /// Bins claimed.
        bins: usize,
        /// Projected dimension claimed.
        dim: usize,
        /// Values given.
        len: usize,
        /// What is wrong.
        problem: String,
    },
    /// A descriptor whose shape differs from the index's.
    #[error(
        "descriptor is {bins} bins × {dim} dims, the index holds {index_bins} bins × {index_dim} \
         dims; build every descriptor with the same DescriptorConfig"
    )]
    Shape {
        /// The descriptor's bins.
        bins: usize,
        /// The descriptor's projected dimension.
        dim: usize,
        /// The index's bins.
        index_bins: usize,
        /// The index's projected dimension.
        index_dim: usize,
    },
    /// A graph node's snapshot could not be described.
    #[error("node {node}: {source}")]
    Node {
        /// The node id.
        node: u32,
        /// Why.
        source: Box<RetrieveError>,
    },
    /// A structure scan ray that is not valid.
    #[error("structure scan ray {ray}: {problem}")]
    Scan {
        /// Position in the scan's ray list.
        ray: usize,
        /// What is wrong.
        problem: String,
    },
    /// The graph has no node with a snapshot, so there is nothing to localise against.
    #[error(
        "the graph has no node with a snapshot (no distinctive object in sight of any node); \
         localisation needs at least one"
    )]
    NoNodes,
}

/// `Err` of a [`RetrieveError::Config`]: `field` = `value` `problem` (the configuration
/// validators' one shape of error).
pub(crate) fn config_error(
    field: &'static str,
    value: String,
    problem: &'static str,
) -> Result<(), RetrieveError> {
    Err(RetrieveError::Config {
        field,
        value,
        problem,
    })
}
