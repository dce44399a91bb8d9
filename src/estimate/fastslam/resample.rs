//! Effective sample size and systematic resampling.
//!
//! After a weighted update, the particle set degenerates (a few particles carry all the
//! weight). Resampling replaces it by an equally weighted set drawn from it; doing so every
//! step throws diversity away, so the filter resamples only when the effective sample size
//! (paper 003, Eq. 20)
//!
//! ```text
//! N_eff = 1 / Σ_i w_i²          (normalised weights)
//! ```
//!
//! falls below a threshold (a fraction of N, [`FastSlamParams::resample_threshold`]).
//!
//! **Systematic resampling** (Kitagawa 1996; the "low-variance sampler" of Probabilistic
//! Robotics, Table 4.4): one uniform offset `u ~ U[0, 1/N)`, the N points `u + k/N`, and
//! particle `i` is copied once for every point in its slice `[C_{i−1}, C_i)` of the cumulative
//! weights. It is unbiased — the expected number of copies of particle `i` is `N·w_i` — and its
//! copy counts are always `⌊N·w_i⌋` or `⌈N·w_i⌉`, the least random an unbiased scheme can be.
//! Cost `O(N)`.
//!
//! [`FastSlamParams::resample_threshold`]: super::FastSlamParams::resample_threshold

use alloc::vec::Vec;

use crate::rng::SeededRng;

/// `(Σ w)² / Σ w²`: `1 / Σ w_i²` for normalised weights, and the same for any positive scaling.
pub fn effective_sample_size(weights: &[f64]) -> f64 {
    let (s, s2) = weights
        .iter()
        .fold((0.0, 0.0), |(s, s2), &w| (s + w, s2 + w * w));
    if s2 > 0.0 { s * s / s2 } else { 0.0 }
}

/// Normalised weights from log-weights (`exp(l_i − max)` then scaled to sum 1), written to
/// `out`. Non-finite log-weights count as zero weight; if none is finite, the weights are
/// uniform. Returns the log of the normaliser, so that `l_i = ln(w_i) + returned`.
pub fn normalise_log_weights(log_weights: &[f64], out: &mut Vec<f64>) -> f64 {
    out.clear();
    let max = log_weights
        .iter()
        .copied()
        .filter(|l| l.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        let n = log_weights.len().max(1) as f64;
        out.extend(log_weights.iter().map(|_| 1.0 / n));
        return 0.0;
    }
    let mut sum = 0.0;
    out.extend(log_weights.iter().map(|&l| {
        let w = if l.is_finite() {
            libm::exp(l - max)
        } else {
            0.0
        };
        sum += w;
        w
    }));
    for w in out.iter_mut() {
        *w /= sum;
    }
    max + libm::log(sum)
}

/// Systematic resampling of `weights` (normalised) with offset `u` in `[0, 1)` (scaled to
/// `[0, 1/N)`): the indices of the `n` particles drawn, in increasing order, written to `out`.
pub fn systematic_with_offset(weights: &[f64], n: usize, u: f64, out: &mut Vec<usize>) {
    out.clear();
    if weights.is_empty() || n == 0 {
        return;
    }
    let step = 1.0 / n as f64;
    let mut target = u * step;
    let mut cumulative = weights[0];
    let mut i = 0;
    for _ in 0..n {
        while target >= cumulative && i + 1 < weights.len() {
            i += 1;
            cumulative += weights[i];
        }
        out.push(i);
        target += step;
    }
}

/// Systematic resampling with a fresh offset from `rng`; see [`systematic_with_offset`].
pub fn systematic(weights: &[f64], n: usize, rng: &mut SeededRng, out: &mut Vec<usize>) {
    let u = rng.unit();
    systematic_with_offset(weights, n, u, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    #[test]
    fn effective_sample_size_of_uniform_and_degenerate_sets() {
        assert!((effective_sample_size(&[0.25; 4]) - 4.0).abs() < 1e-12);
        assert!((effective_sample_size(&[1.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((effective_sample_size(&[3.0, 3.0]) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn log_weights_normalise_without_underflow() {
        let mut w = Vec::new();
        let z = normalise_log_weights(&[-1000.0, -1000.0 + libm::log(3.0), f64::NAN], &mut w);
        assert!((w[0] - 0.25).abs() < 1e-12 && (w[1] - 0.75).abs() < 1e-12 && w[2] == 0.0);
        assert!((libm::log(w[1]) + z - (-1000.0 + libm::log(3.0))).abs() < 1e-9);
        normalise_log_weights(&[f64::NEG_INFINITY; 2], &mut w);
        assert_eq!(w, vec![0.5, 0.5]);
    }

    #[test]
    fn copy_counts_are_floor_or_ceil_and_unbiased() {
        let weights = [0.05, 0.3, 0.0, 0.4, 0.125, 0.125];
        let n = 7;
        let mut rng = SeededRng::new(3);
        let mut idx = Vec::new();
        let mut total = [0u64; 6];
        let trials = 200_000;
        for _ in 0..trials {
            systematic(&weights, n, &mut rng, &mut idx);
            assert_eq!(idx.len(), n);
            assert!(idx.windows(2).all(|w| w[0] <= w[1]));
            let mut counts = [0u64; 6];
            for &i in &idx {
                counts[i] += 1;
            }
            for (i, &c) in counts.iter().enumerate() {
                let e = n as f64 * weights[i];
                assert!(
                    c as f64 >= libm::floor(e) - 1e-9 && c as f64 <= libm::ceil(e) + 1e-9,
                    "particle {i}: {c} copies, expected {e}"
                );
                total[i] += c;
            }
        }
        for (i, &t) in total.iter().enumerate() {
            let mean = t as f64 / trials as f64;
            let e = n as f64 * weights[i];
            assert!(
                (mean - e).abs() < 0.01,
                "particle {i}: mean {mean}, expected {e}"
            );
        }
    }
}
