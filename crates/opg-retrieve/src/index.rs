//! Many node descriptors and the two-stage query (design.md §4.4): a shift-invariant prefilter
//! (DFT magnitudes, an upper bound on the best-shift cosine) keeps `M` candidates, then the exact
//! search over all circular shifts ranks them.

use crate::kernels::{
    LANES, best_shift, prefilter_block, prefilter_len, prefilter_vector, shift_scores,
};
use crate::{Descriptor, IndexConfig, RetrieveError};
use rayon::prelude::*;
use serde::Serialize;
use std::cmp::Ordering;

/// One retrieved node.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Match {
    /// Position of the node's descriptor in the index (insertion order); the caller maps it to
    /// its `NavNodeId`.
    pub node: usize,
    /// Cosine of the query and the node's descriptor at the best circular shift.
    pub score: f32,
    /// The query frame's yaw in the node's frame at the best shift, sub-bin refined, in
    /// (−π, π]: for a node in world bearings and a query in base bearings, the robot's world
    /// heading (see [`crate::kernels::shift_scores`]).
    pub heading_rad: f64,
}

/// Nodes per parallel work item of a scan: large enough that scheduling is negligible, small
/// enough that 10k nodes still spread over the cores.
const CHUNK: usize = 1024;

/// Total order of (score, node): higher score first, ties to the lower node.
fn rank(a: &(f32, usize), b: &(f32, usize)) -> Ordering {
    b.0.total_cmp(&a.0).then(a.1.cmp(&b.1))
}

/// Keeps the `k` best of `items` under [`rank`], sorted. The order is total, so the result is
/// the same whatever order the items came in.
fn top(mut items: Vec<(f32, usize)>, k: usize) -> Vec<(f32, usize)> {
    if k == 0 {
        return Vec::new();
    }
    if items.len() > k {
        items.select_nth_unstable_by(k - 1, rank);
        items.truncate(k);
    }
    items.sort_unstable_by(rank);
    items
}

/// [`top`] for matches, ordered by (score, node).
fn top_matches(mut items: Vec<Match>, k: usize) -> Vec<Match> {
    let by = |a: &Match, b: &Match| rank(&(a.score, a.node), &(b.score, b.node));
    if k == 0 {
        return Vec::new();
    }
    if items.len() > k {
        items.select_nth_unstable_by(k - 1, by);
        items.truncate(k);
    }
    items.sort_unstable_by(by);
    items
}

/// Descriptors of many nodes with their prefilter vectors, stored contiguously.
#[derive(Clone, Debug)]
pub struct DescriptorIndex {
    bins: usize,
    dim: usize,
    config: IndexConfig,
    /// `len · bins · dim`.
    descriptors: Vec<f32>,
    /// Prefilter vectors in blocks of [`LANES`] nodes, interleaved: value `j` of node
    /// `LANES · b + l` at `[b · LANES · prefilter_len + j · LANES + l]` (so that the scan
    /// computes eight bounds at once without horizontal sums); the last block is zero-padded.
    prefilter: Vec<f32>,
    len: usize,
}

impl DescriptorIndex {
    /// An empty index for descriptors of `bins × dim`.
    ///
    /// Errors: `config` invalid for `bins`, or `bins`/`dim` out of range.
    pub fn new(bins: usize, dim: usize, config: IndexConfig) -> Result<Self, RetrieveError> {
        crate::DescriptorConfig {
            bins,
            dim,
            ..crate::DescriptorConfig::default()
        }
        .validate()?;
        config.validate(bins)?;
        Ok(Self {
            bins,
            dim,
            config,
            descriptors: Vec::new(),
            prefilter: Vec::new(),
            len: 0,
        })
    }

    /// An index of `descriptors` (node `i` = `descriptors[i]`); prefilter vectors are computed
    /// in parallel. Errors: an invalid `config`, or descriptors of different shapes (the first
    /// sets the shape); an empty list gives an error too, as there is no shape to take.
    pub fn from_descriptors(
        descriptors: &[Descriptor],
        config: IndexConfig,
    ) -> Result<Self, RetrieveError> {
        let first = descriptors.first().ok_or(RetrieveError::Config {
            field: "descriptors",
            value: "0".into(),
            problem: "must not be empty (use DescriptorIndex::new for an empty index)",
        })?;
        let mut index = Self::new(first.bins(), first.dim(), config)?;
        for d in descriptors {
            index.check_shape(d)?;
        }
        let (bins, dim) = (index.bins, index.dim);
        let freqs = index.config.prefilter_frequencies;
        let p_len = prefilter_len(freqs, dim);
        index.descriptors = descriptors
            .iter()
            .flat_map(|d| d.as_raw().iter().copied())
            .collect();
        index.len = descriptors.len();
        index.prefilter = vec![0.0; descriptors.len().div_ceil(LANES) * LANES * p_len];
        index
            .prefilter
            .par_chunks_mut(LANES * p_len)
            .zip(descriptors.par_chunks(LANES))
            .for_each(|(block, ds)| {
                let mut v = vec![0.0; p_len];
                for (l, d) in ds.iter().enumerate() {
                    prefilter_vector(d.as_raw(), bins, dim, freqs, &mut v);
                    for (j, x) in v.iter().enumerate() {
                        block[j * LANES + l] = *x;
                    }
                }
            });
        Ok(index)
    }

    fn check_shape(&self, d: &Descriptor) -> Result<(), RetrieveError> {
        if (d.bins(), d.dim()) != (self.bins, self.dim) {
            return Err(RetrieveError::Shape {
                bins: d.bins(),
                dim: d.dim(),
                index_bins: self.bins,
                index_dim: self.dim,
            });
        }
        Ok(())
    }

    /// Adds a node; returns its index. Errors when its shape differs from the index's.
    ///
    /// Complexity: O(N² · d) (its prefilter vector).
    pub fn push(&mut self, d: &Descriptor) -> Result<usize, RetrieveError> {
        self.check_shape(d)?;
        let p_len = self.prefilter_len();
        let (block, lane) = (self.len / LANES, self.len % LANES);
        if lane == 0 {
            self.prefilter.resize((block + 1) * LANES * p_len, 0.0);
        }
        let mut v = vec![0.0; p_len];
        prefilter_vector(
            d.as_raw(),
            self.bins,
            self.dim,
            self.config.prefilter_frequencies,
            &mut v,
        );
        let start = block * LANES * p_len;
        for (j, x) in v.iter().enumerate() {
            self.prefilter[start + j * LANES + lane] = *x;
        }
        self.descriptors.extend_from_slice(d.as_raw());
        self.len += 1;
        Ok(self.len - 1)
    }

    /// Nodes held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no node is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Angular bins of the descriptors.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// Projected dimension of the descriptors.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The query configuration.
    pub fn config(&self) -> &IndexConfig {
        &self.config
    }

    /// Sets the number of prefilter candidates `M` (≥ 1).
    pub fn set_candidates(&mut self, candidates: usize) -> Result<(), RetrieveError> {
        let c = IndexConfig {
            candidates,
            ..self.config.clone()
        };
        c.validate(self.bins)?;
        self.config = c;
        Ok(())
    }

    fn prefilter_len(&self) -> usize {
        prefilter_len(self.config.prefilter_frequencies, self.dim)
    }

    /// Bytes held per node: its descriptor and its prefilter vector.
    pub fn bytes_per_node(&self) -> usize {
        (self.bins * self.dim + self.prefilter_len()) * std::mem::size_of::<f32>()
    }

    /// The raw descriptor of node `i`.
    pub fn descriptor(&self, i: usize) -> Option<&[f32]> {
        let n = self.bins * self.dim;
        self.descriptors.get(i * n..(i + 1) * n)
    }

    /// The prefilter score (upper bound on the best-shift cosine, up to f32 rounding) of every
    /// node against `query`, in node order.
    ///
    /// Complexity: O(L · F · d) for L nodes.
    pub fn prefilter_scores(&self, query: &Descriptor) -> Result<Vec<f32>, RetrieveError> {
        self.check_shape(query)?;
        let q = self.query_prefilter(query);
        let mut out: Vec<f32> = self
            .prefilter
            .par_chunks(LANES * self.prefilter_len())
            .with_min_len(CHUNK / LANES)
            .flat_map_iter(|block| {
                let mut lanes = [0.0f32; LANES];
                prefilter_block(&q, block, &mut lanes);
                lanes
            })
            .collect();
        out.truncate(self.len);
        Ok(out)
    }

    fn query_prefilter(&self, query: &Descriptor) -> Vec<f32> {
        let mut q = vec![0.0; self.prefilter_len()];
        prefilter_vector(
            query.as_raw(),
            self.bins,
            self.dim,
            self.config.prefilter_frequencies,
            &mut q,
        );
        q
    }

    /// Exact best shift of node `i`.
    fn exact(&self, query: &[f32], i: usize, scores: &mut [f32]) -> Match {
        let n = self.bins * self.dim;
        shift_scores(
            query,
            &self.descriptors[i * n..(i + 1) * n],
            self.bins,
            self.dim,
            scores,
        );
        let (_, score, heading_rad) = best_shift(scores);
        Match {
            node: i,
            score,
            heading_rad,
        }
    }

    fn rank_exact(&self, query: &[f32], nodes: &[usize], top_k: usize) -> Vec<Match> {
        let matches: Vec<Match> = nodes
            .par_iter()
            .with_min_len(16)
            .map_init(
                || vec![0.0f32; self.bins],
                |scores, &i| self.exact(query, i, scores),
            )
            .collect();
        top_matches(matches, top_k)
    }

    /// The `top_k` best nodes for `query` (paper §III-D.2: `v* = argmax_i cos(s_query, s_i)`
    /// over circular shifts), sorted by score descending, ties by lower node.
    ///
    /// The prefilter keeps the `max(M, top_k)` nodes with the highest upper bound
    /// ([`crate::kernels::prefilter_vector`]), which are then searched exactly over all shifts;
    /// with `M ≥ len` the answer equals [`DescriptorIndex::query_exact`]. The result does not
    /// depend on the thread count (per-node scores are computed sequentially; selection uses a
    /// total order).
    ///
    /// Errors: `query` of another shape than the index.
    ///
    /// Complexity: O(L · F · d + M · N² · d).
    pub fn query(&self, query: &Descriptor, top_k: usize) -> Result<Vec<Match>, RetrieveError> {
        self.check_shape(query)?;
        let keep = self.config.candidates.max(top_k).min(self.len());
        if keep == 0 {
            return Ok(Vec::new());
        }
        let q = self.query_prefilter(query);
        let p_len = self.prefilter_len();
        let len = self.len;
        let chunk_tops: Vec<Vec<(f32, usize)>> = self
            .prefilter
            .par_chunks(CHUNK * p_len)
            .enumerate()
            .map(|(c, chunk)| {
                let mut scored = Vec::with_capacity(CHUNK);
                let mut lanes = [0.0f32; LANES];
                for (b, block) in chunk.chunks_exact(LANES * p_len).enumerate() {
                    prefilter_block(&q, block, &mut lanes);
                    let first = c * CHUNK + b * LANES;
                    for (l, s) in lanes.iter().enumerate() {
                        if first + l < len {
                            scored.push((*s, first + l));
                        }
                    }
                }
                top(scored, keep)
            })
            .collect();
        let candidates: Vec<usize> = top(chunk_tops.into_iter().flatten().collect(), keep)
            .into_iter()
            .map(|(_, i)| i)
            .collect();
        Ok(self.rank_exact(query.as_raw(), &candidates, top_k))
    }

    /// The `top_k` best nodes by brute force: every node, every shift (the reference for
    /// [`DescriptorIndex::query`]). Same order and determinism.
    ///
    /// Complexity: O(L · N² · d).
    pub fn query_exact(
        &self,
        query: &Descriptor,
        top_k: usize,
    ) -> Result<Vec<Match>, RetrieveError> {
        self.check_shape(query)?;
        let all: Vec<usize> = (0..self.len()).collect();
        Ok(self.rank_exact(query.as_raw(), &all, top_k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_is_total_and_order_free() {
        let items = vec![(0.5, 3), (0.9, 7), (0.5, 1), (0.9, 2), (0.1, 0)];
        let t = top(items.clone(), 3);
        assert_eq!(t, vec![(0.9, 2), (0.9, 7), (0.5, 1)]);
        let mut rev = items;
        rev.reverse();
        assert_eq!(top(rev, 3), t);
        assert!(top(vec![(1.0, 0)], 0).is_empty());
    }
}
