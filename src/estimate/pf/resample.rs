//! Resampling schemes and the effective sample size, paper 000 §3.2 step 3 ("systematic
//! resampling when N_eff < N_thr") and paper 001 §2.2.3 (resampling against degeneracy).
//!
//! Every scheme is **unbiased**: the expected number of copies of particle `i` is exactly
//! `N · w_i` (tested in `tests/estimate_pf.rs` against that expectation with statistical
//! bounds). They differ in variance: multinomial > residual > stratified ≥ systematic.
//!
//! - [`Resampling::Systematic`] (default): one uniform `u ~ U[0, 1/N)`, points `u + k/N`.
//! - [`Resampling::Stratified`]: one uniform per stratum, `(k + u_k)/N`.
//! - [`Resampling::Residual`]: `⌊N w_i⌋` deterministic copies, then `R = N − Σ⌊N w_i⌋` draws
//!   from the residuals `N w_i − ⌊N w_i⌋` (normalised by `R`), multinomially. A widespread Python
//!   implementation subtracts the copy counts from `w_i` instead of from `N w_i`, which gives
//!   negative residuals to every particle with a copy and biases the draw towards the light
//!   particles; the unbiasedness test catches exactly that mistake.
//! - [`Resampling::Multinomial`]: `N` independent draws, by merging sorted uniforms (made in
//!   O(N) from exponential spacings) with the cumulative weights.
//!
//! All write ascending parent indices into a caller's buffer and allocate nothing.

use crate::rng::SeededRng;

/// A resampling scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Resampling {
    /// One random offset, evenly spaced points (lowest variance; the paper's choice).
    #[default]
    Systematic,
    /// One random point per stratum `[k/N, (k+1)/N)`.
    Stratified,
    /// Deterministic copies of the integer parts, multinomial on the residuals.
    Residual,
    /// Independent draws.
    Multinomial,
}

impl core::str::FromStr for Resampling {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "systematic" => Ok(Resampling::Systematic),
            "stratified" => Ok(Resampling::Stratified),
            "residual" => Ok(Resampling::Residual),
            "multinomial" => Ok(Resampling::Multinomial),
            _ => Err("expected systematic, stratified, residual or multinomial"),
        }
    }
}

/// Effective sample size `1 / Σ w_i²` of normalised weights.
#[inline]
pub fn effective_sample_size(weights: &[f64]) -> f64 {
    let s2: f64 = weights.iter().map(|w| w * w).sum();
    if s2 > 0.0 { 1.0 / s2 } else { 0.0 }
}

/// Writes into `out` (`out.len()` draws) the parents chosen from the normalised `weights`
/// (which must sum to 1; `out` may be longer or shorter than `weights`). `scratch` must be at least as long as `weights`
/// (residual and multinomial use it). Indices come out ascending.
pub fn resample(
    scheme: Resampling,
    weights: &[f64],
    rng: &mut SeededRng,
    out: &mut [usize],
    scratch: &mut [f64],
) {
    let n = out.len();
    if n == 0 || weights.is_empty() {
        return;
    }
    match scheme {
        Resampling::Systematic => {
            let u0 = rng.unit();
            walk(weights, out, |k| (k as f64 + u0) / n as f64);
        }
        Resampling::Stratified => walk(weights, out, |k| (k as f64 + rng.unit()) / n as f64),
        Resampling::Multinomial => multinomial(weights, 1.0, rng, out),
        Resampling::Residual => {
            let mut k = 0;
            let mut residual_total = 0.0;
            for (i, &w) in weights.iter().enumerate() {
                let nw = n as f64 * w;
                let copies = (libm::floor(nw) as usize).min(n - k);
                for slot in &mut out[k..k + copies] {
                    *slot = i;
                }
                k += copies;
                // The residual of N·w_i, not of w_i.
                scratch[i] = (nw - copies as f64).max(0.0);
                residual_total += scratch[i];
            }
            if k < n {
                multinomial(
                    &scratch[..weights.len()],
                    residual_total,
                    rng,
                    &mut out[k..],
                );
                insertion_sort(out);
            }
        }
    }
}

/// Walks the cumulative weights with the increasing points `point(k)`, `k = 0..out.len()`.
#[inline]
fn walk(weights: &[f64], out: &mut [usize], mut point: impl FnMut(usize) -> f64) {
    let last = weights.len() - 1;
    let mut i = 0;
    let mut cum = weights[0];
    for (k, slot) in out.iter_mut().enumerate() {
        let u = point(k);
        while u >= cum && i < last {
            i += 1;
            cum += weights[i];
        }
        *slot = i;
    }
}

/// `out.len()` independent draws from `weights / total`, ascending: sorted uniforms are the
/// normalised partial sums of `n + 1` exponentials (Devroye, ch. V.3).
fn multinomial(weights: &[f64], total: f64, rng: &mut SeededRng, out: &mut [usize]) {
    let n = out.len();
    // First pass: the sum of the n + 1 exponentials, on a copy of the generator.
    let mut probe = rng.clone();
    let mut sum = 0.0;
    for _ in 0..=n {
        sum += probe.exponential(1.0);
    }
    let last = weights.len() - 1;
    let mut i = 0;
    let mut cum = weights[0] / total;
    let mut acc = 0.0;
    for slot in out.iter_mut() {
        acc += rng.exponential(1.0);
        let u = acc / sum;
        while u >= cum && i < last {
            i += 1;
            cum += weights[i] / total;
        }
        *slot = i;
    }
    rng.exponential(1.0); // the (n+1)-th spacing, so `rng` ends where `probe` did
}

/// Insertion sort: the output is two ascending runs, so this is cheap.
fn insertion_sort(v: &mut [usize]) {
    for k in 1..v.len() {
        let x = v[k];
        let mut j = k;
        while j > 0 && v[j - 1] > x {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_are_ascending_and_in_range_and_ess_is_right() {
        let w = [0.1, 0.4, 0.0, 0.3, 0.2];
        let mut rng = SeededRng::new(3);
        let mut scratch = [0.0; 5];
        for scheme in [
            Resampling::Systematic,
            Resampling::Stratified,
            Resampling::Residual,
            Resampling::Multinomial,
        ] {
            for _ in 0..100 {
                let mut out = [0usize; 5];
                resample(scheme, &w, &mut rng, &mut out, &mut scratch);
                assert!(out.windows(2).all(|p| p[0] <= p[1]), "{scheme:?} {out:?}");
                assert!(out.iter().all(|&i| i < 5 && i != 2), "{scheme:?} {out:?}");
            }
        }
        assert!((effective_sample_size(&[0.25; 4]) - 4.0).abs() < 1e-12);
        assert!((effective_sample_size(&[1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert_eq!("residual".parse(), Ok(Resampling::Residual));
    }

    #[test]
    fn residual_keeps_the_integer_parts() {
        let w = [0.5, 0.25, 0.125, 0.125];
        let mut out = [0usize; 8];
        let mut scratch = [0.0; 4];
        resample(
            Resampling::Residual,
            &w,
            &mut SeededRng::new(1),
            &mut out,
            &mut scratch,
        );
        assert_eq!(out, [0, 0, 0, 0, 1, 1, 2, 3]);
    }
}
