//! The numeric kernels: dot products, the circular-shift score (paper §III-D.2,
//! `v* = argmax_i max_k cos(s_query, shift_k(s_i))`), the sub-bin heading fit, and the DFT
//! magnitude prefilter with its upper bound.
//!
//! All kernels are sequential and sum in a fixed order, so a result never depends on the thread
//! that computed it.

use std::f64::consts::TAU;

/// Dot product of two equal-length slices, summed in eight lanes then in lane order (fixed
/// order: deterministic, and the compiler vectorises it).
///
/// Complexity: O(n).
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0f32; 8];
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let lanes = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    lanes + tail
}

/// Scores of every circular shift of a node descriptor against a query descriptor.
///
/// Convention (the heading convention of the crate): descriptors are bin-major (`bins` rows of
/// `dim`); `shift_k(s)[b] = s[(b + k) mod N]`, and `out[k] = ⟨query, shift_k(node)⟩`. With the
/// node in **world** bearings and the query in **base** bearings, an object at world bearing
/// `β_w = β_b + yaw` lands in node bin `b + k` when it is in query bin `b` and `yaw = k · 2π/N`:
/// the best `k` estimates the robot's world yaw.
///
/// Arguments: `query`, `node`: `bins · dim` values each; `out`: `bins` scores.
///
/// Returns: nothing; fills `out`. For unit descriptors the scores are cosines.
///
/// Complexity: O(N² · d).
pub fn shift_scores(query: &[f32], node: &[f32], bins: usize, dim: usize, out: &mut [f32]) {
    debug_assert_eq!(query.len(), bins * dim);
    debug_assert_eq!(node.len(), bins * dim);
    debug_assert_eq!(out.len(), bins);
    let n = bins * dim;
    for (k, o) in out.iter_mut().enumerate() {
        let split = k * dim;
        // query[b] · node[b + k]: the query's first N − k bins meet the node's last N − k.
        *o = dot(&query[..n - split], &node[split..]) + dot(&query[n - split..], &node[..split]);
    }
}

/// The best shift of a score row and the heading it gives.
///
/// Arguments: `scores`: `out` of [`shift_scores`] (N ≥ 3 values).
///
/// Returns: `(k, score, heading_rad)`: the first shift with the highest score; its score; and
/// `wrap_angle((k + δ) · 2π/N)` where `δ ∈ [−½, ½]` is the vertex of the parabola through the
/// scores at `k − 1, k, k + 1` (circularly), 0 when they do not make a peak.
///
/// Complexity: O(N).
pub fn best_shift(scores: &[f32]) -> (usize, f32, f64) {
    let n = scores.len();
    let mut k = 0;
    for (i, s) in scores.iter().enumerate() {
        if s.total_cmp(&scores[k]).is_gt() {
            k = i;
        }
    }
    let s0 = f64::from(scores[k]);
    let sm = f64::from(scores[(k + n - 1) % n]);
    let sp = f64::from(scores[(k + 1) % n]);
    let denom = sm - 2.0 * s0 + sp;
    let delta = if denom < 0.0 {
        (0.5 * (sm - sp) / denom).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let heading = opg_core::geometry::wrap_angle((k as f64 + delta) * TAU / n as f64);
    (k, scores[k], heading)
}

/// Number of values of a prefilter vector: `frequencies · dim` magnitudes and one residual.
pub fn prefilter_len(frequencies: usize, dim: usize) -> usize {
    frequencies * dim + 1
}

/// The shift-invariant prefilter vector of a descriptor: per projected dimension `j`, the DFT
/// over bins `X_j[f] = Σ_b s[b][j] e^{−2πi f b / N}`, `f = 0 ..= N/2`; kept are
/// `m[f][j] = sqrt(c_f / N) · |X_j[f]|` for `f < frequencies` (`c_f = 1` for `f = 0` and
/// `f = N/2`, else 2: the weight of the frequency and its mirror), then the residual
/// `r = sqrt(Σ_{f ≥ frequencies} c_f / N · |X_j[f]|²)`.
///
/// Why it bounds the exact score: a circular shift only turns the phase of each `X_j[f]`, and
/// `⟨q, shift_k(s)⟩ = (1/N) Σ_j Σ_f Re(Q_j[f]* S_j[f] e^{2πi f k/N}) ≤ Σ_j Σ_f (c_f/N) |Q||S|`,
/// whose dropped frequencies are at most `r_q · r_s` (Cauchy–Schwarz). So
/// `⟨p(q), p(s)⟩ ≥ max_k ⟨q, shift_k(s)⟩` for every `k` ([`prefilter_bound`]).
///
/// Arguments: `desc`: `bins · dim` values; `out`: [`prefilter_len`] values.
///
/// Complexity: O(F · N · d) (a direct DFT of the kept frequencies, built once per node).
pub fn prefilter_vector(
    desc: &[f32],
    bins: usize,
    dim: usize,
    frequencies: usize,
    out: &mut [f32],
) {
    debug_assert_eq!(desc.len(), bins * dim);
    debug_assert_eq!(out.len(), prefilter_len(frequencies, dim));
    let mut re = vec![0.0f64; dim];
    let mut im = vec![0.0f64; dim];
    let mut kept = 0.0f64;
    for f in 0..frequencies {
        re.iter_mut().for_each(|x| *x = 0.0);
        im.iter_mut().for_each(|x| *x = 0.0);
        for (b, row) in desc.chunks_exact(dim).enumerate() {
            // (f · b) mod N keeps the angle small and exact.
            let a = -TAU * ((f * b) % bins) as f64 / bins as f64;
            let (s, c) = a.sin_cos();
            for j in 0..dim {
                let v = f64::from(row[j]);
                re[j] += v * c;
                im[j] += v * s;
            }
        }
        let c_f = if f == 0 || 2 * f == bins { 1.0 } else { 2.0 };
        let w = c_f / bins as f64;
        for j in 0..dim {
            let power = w * (re[j] * re[j] + im[j] * im[j]);
            kept += power;
            out[f * dim + j] = power.sqrt() as f32;
        }
    }
    // Parseval: the whole spectrum holds the descriptor's energy, so the dropped frequencies
    // hold the rest (computed in f64; clamped against rounding).
    let energy: f64 = desc.iter().map(|x| f64::from(*x) * f64::from(*x)).sum();
    let residual = if frequencies == bins / 2 + 1 {
        0.0
    } else {
        (energy - kept).max(0.0)
    };
    out[frequencies * dim] = residual.sqrt() as f32;
}

/// The prefilter score: an upper bound (up to f32 rounding) on the best-shift score of the two
/// descriptors whose [`prefilter_vector`]s are given.
///
/// Complexity: O(F · d).
pub fn prefilter_bound(query: &[f32], node: &[f32]) -> f32 {
    dot(query, node)
}

/// Nodes per interleaved prefilter block.
pub const LANES: usize = 8;

/// [`prefilter_bound`] of `query` against the [`LANES`] nodes of an interleaved block (value
/// `j` of lane `l` at `block[j · LANES + l]`), summed over `j` in order.
///
/// Complexity: O(F · d · LANES).
pub fn prefilter_block(query: &[f32], block: &[f32], out: &mut [f32; LANES]) {
    debug_assert_eq!(block.len(), query.len() * LANES);
    let mut acc = [0f32; LANES];
    for (q, lanes) in query.iter().zip(block.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] += q * lanes[l];
        }
    }
    *out = acc;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_naive() {
        let a: Vec<f32> = (0..37).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..37).map(|i| (i as f32 * 0.11).cos()).collect();
        let naive: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - naive).abs() < 1e-5);
    }

    #[test]
    fn shift_scores_follow_the_convention() {
        // Node: a spike in bin 5. Query: the same spike in bin 2 → yaw = 3 bins.
        let (bins, dim) = (12, 2);
        let mut node = vec![0.0; bins * dim];
        node[5 * dim] = 1.0;
        let mut query = vec![0.0; bins * dim];
        query[2 * dim] = 1.0;
        let mut out = vec![0.0; bins];
        shift_scores(&query, &node, bins, dim, &mut out);
        let (k, s, h) = best_shift(&out);
        assert_eq!((k, s), (3, 1.0));
        assert!((h - 3.0 * TAU / 12.0).abs() < 1e-12);
    }

    #[test]
    fn parabola_refines_between_bins() {
        // Symmetric neighbours → no offset; a higher right neighbour moves it right.
        let (_, _, h) = best_shift(&[0.0, 0.5, 1.0, 0.5, 0.0, 0.0]);
        assert!((h - 2.0 * TAU / 6.0).abs() < 1e-12);
        let (_, _, h) = best_shift(&[0.0, 0.2, 1.0, 0.8, 0.0, 0.0]);
        let k = h / (TAU / 6.0);
        assert!(k > 2.2 && k < 2.5, "{k}");
        // A flat row is no peak: the integer shift.
        let (k, _, h) = best_shift(&[1.0; 6]);
        assert_eq!((k, h), (0, 0.0));
    }

    #[test]
    fn full_spectrum_has_the_descriptor_energy() {
        let (bins, dim) = (9, 3);
        let d: Vec<f32> = (0..bins * dim)
            .map(|i| ((i * 7 % 5) as f32) - 2.0)
            .collect();
        let energy: f32 = d.iter().map(|x| x * x).sum();
        for freqs in 1..=bins / 2 + 1 {
            let mut p = vec![0.0; prefilter_len(freqs, dim)];
            prefilter_vector(&d, bins, dim, freqs, &mut p);
            let e: f32 = p.iter().map(|x| x * x).sum();
            assert!(
                (e - energy).abs() < 1e-3 * energy,
                "{freqs}: {e} vs {energy}"
            );
        }
    }
}
