//! Descriptor configuration, projection and index together: what `opg localize` needs once the
//! graph has given it node snapshots (or stored descriptors) and the robot an observation.

use crate::RetrieveError;
use crate::{Descriptor, DescriptorConfig, DescriptorIndex, IndexConfig, Match, Projection};
use opg_core::observation::{Keypoint, Observation};

/// Node localisation over a set of nodes (paper §III-D.2).
#[derive(Clone, Debug)]
pub struct Localizer {
    config: DescriptorConfig,
    projection: Projection,
    index: DescriptorIndex,
}

impl Localizer {
    /// An empty localiser for features of `feature_dim` values.
    ///
    /// Errors: an invalid configuration, or `config.dim > feature_dim`.
    pub fn new(
        feature_dim: usize,
        config: DescriptorConfig,
        index_config: IndexConfig,
    ) -> Result<Self, RetrieveError> {
        let projection = Projection::new(feature_dim, &config)?;
        let index = DescriptorIndex::new(config.bins, config.dim, index_config)?;
        Ok(Self {
            config,
            projection,
            index,
        })
    }

    /// A localiser over stored node descriptors (e.g. from a graph file, which stores `config`
    /// and each node's [`Descriptor::as_raw`]); node `i` = `descriptors[i]`. The prefilter
    /// vectors are computed in parallel.
    ///
    /// Errors: as [`Localizer::new`], or a descriptor whose shape is not `config`'s.
    pub fn from_descriptors(
        feature_dim: usize,
        config: DescriptorConfig,
        index_config: IndexConfig,
        descriptors: &[Descriptor],
    ) -> Result<Self, RetrieveError> {
        let mut loc = Self::new(feature_dim, config, index_config.clone())?;
        if let Some(d) = descriptors.first() {
            if (d.bins(), d.dim()) != (loc.config.bins, loc.config.dim) {
                return Err(RetrieveError::Shape {
                    bins: d.bins(),
                    dim: d.dim(),
                    index_bins: loc.config.bins,
                    index_dim: loc.config.dim,
                });
            }
            loc.index = DescriptorIndex::from_descriptors(descriptors, index_config)?;
        }
        Ok(loc)
    }

    /// The descriptor of `keypoints` under this localiser's configuration.
    pub fn describe(&self, keypoints: &[Keypoint]) -> Result<Descriptor, RetrieveError> {
        Descriptor::build(keypoints, &self.config, &self.projection)
    }

    /// Adds a node from its snapshot (world-frame bearings); returns its index.
    pub fn add_node(&mut self, snapshot: &[Keypoint]) -> Result<usize, RetrieveError> {
        let d = self.describe(snapshot)?;
        self.index.push(&d)
    }

    /// Adds a node from a stored descriptor; returns its index.
    pub fn add_descriptor(&mut self, descriptor: &Descriptor) -> Result<usize, RetrieveError> {
        self.index.push(descriptor)
    }

    /// The `top_k` nodes for a live observation (base-frame bearings); each match's
    /// `heading_rad` is the robot's world yaw estimate at that node.
    ///
    /// The observation is validated first (at least one keypoint, field of view in (0, 2π],
    /// features of the graph's dimension). A narrower field of view is matched as if the unseen
    /// sector were empty, which lowers the scores of all nodes alike.
    pub fn localize(
        &self,
        observation: &Observation,
        top_k: usize,
    ) -> Result<Vec<Match>, RetrieveError> {
        observation.validate(self.projection.feature_dim())?;
        let q = self.describe(&observation.keypoints)?;
        self.index.query(&q, top_k)
    }

    /// The descriptor configuration (store it with the graph).
    pub fn config(&self) -> &DescriptorConfig {
        &self.config
    }

    /// The projection.
    pub fn projection(&self) -> &Projection {
        &self.projection
    }

    /// The index.
    pub fn index(&self) -> &DescriptorIndex {
        &self.index
    }

    /// The index, mutably (to change the candidate count).
    pub fn index_mut(&mut self) -> &mut DescriptorIndex {
        &mut self.index
    }
}
