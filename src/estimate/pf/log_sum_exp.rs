//! The log-mean-exp of a particle's likelihood terms, with a branch-free `exp`.
//!
//! Every particle's weight is a log-mean-exp over its observations (the KDE likelihood of
//! paper 000 §3.4, Eq. 9: `ln((1/M) Σ_j K_h_j(r_j))`), so a weighing step at 64 particles and
//! 50 features evaluates 3 200 exponentials. `libm::exp` (the `no_std` exponential) is a
//! branchy scalar routine that dominated that step; [`exp_nonpositive`] is the textbook
//! Cody–Waite reduction with a degree-12 polynomial — a handful of independent multiply-adds
//! per term, no branches, no tables — and [`log_mean_exp`] sums with four accumulators so that
//! consecutive terms overlap in the pipeline (and vectorise).
//!
//! Accuracy: within 2 ulp of the correctly rounded `exp` on `[-708, 0]` (the test checks
//! 4·10⁻¹⁶ relative against `libm::exp` over that range), so weights agree with the `libm`
//! version to rounding.

/// `exp(x)` for `x ≤ 0`; inputs below −708 give `exp(−708)` (≈ 3·10⁻³⁰⁸) and NaN gives NaN
/// or that floor (callers drop such terms).
///
/// `x = k ln 2 + r` with `k = round(x / ln 2)` and `|r| ≤ ln 2 / 2` (the split of `ln 2` in a
/// high part with 11 trailing zero bits, so `k · LN2_HI` is exact, and a low part), `exp(r)`
/// by its Taylor polynomial of degree 12 (truncation error `|r|¹³/13! < 2·10⁻¹⁶`), and `2^k`
/// put into the exponent bits.
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f64 {
    const LOG2_E: f64 = core::f64::consts::LOG2_E;
    // fdlibm's split of ln 2 (≈ 6.93147180369e-1 and 1.90821492927e-10), bit for bit.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // Adding 1.5·2⁵² rounds to an integer (ties to even) and leaves it in the low bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let x = x.clamp(-708.0, 0.0);
    let shifted = x * LOG2_E + ROUND;
    let k = shifted - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // `k ∈ [−1022, 0]`: the biased exponent `k + 1023` is a normal one.
    let k_int = shifted.to_bits().wrapping_sub(ROUND.to_bits()) as i64;
    let scale = f64::from_bits(((k_int + 1023) as u64) << 52);
    p * scale
}

/// Terms more than this far below the largest are left out of the sum: `e⁻⁴⁰ ≈ 4·10⁻¹⁸` of
/// the largest term, below the sum's rounding for any realistic count of terms.
const NEGLIGIBLE: f64 = -40.0;

/// `ln((1/M) Σ_j e^{t_j})` by log-sum-exp (no underflow however negative the terms), `−∞` for
/// no terms. NaN terms are left out of the sum (they still count in `M`); when no term is
/// finite the result is the largest (`−∞` if every term is `−∞` or NaN, `+∞` for a `+∞` term).
///
/// Always inlined, so that a caller compiled for wider vectors (the AVX2 build of
/// [`PackedObservations`](super::packed::PackedObservations)) vectorises it too.
///
/// `terms` is overwritten with each term's share `e^{t_j − max}` (a separate pass, which
/// vectorises fully, before the sum).
#[inline(always)]
pub fn log_mean_exp(terms: &mut [f64]) -> f64 {
    let m = terms.len();
    if m == 0 {
        return f64::NEG_INFINITY;
    }
    let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        // Nothing finite to sum (all −∞ or NaN), or a +∞ term that dominates the sum.
        return max;
    }
    for t in terms.iter_mut() {
        *t = term(*t - max);
    }
    let mut acc = [0.0f64; 4];
    let mut chunks = terms.chunks_exact(4);
    for c in &mut chunks {
        for (a, &e) in acc.iter_mut().zip(c) {
            *a += e;
        }
    }
    for (a, &e) in acc.iter_mut().zip(chunks.remainder()) {
        *a += e;
    }
    let sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    max + libm::log(sum) - libm::log(m as f64)
}

/// One term's share `e^d` (`d ≤ 0`), zero when negligible or NaN.
#[inline(always)]
fn term(d: f64) -> f64 {
    let e = exp_nonpositive(d);
    if d > NEGLIGIBLE { e } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    fn ulps(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs() / f64::EPSILON
    }

    #[test]
    fn exp_agrees_with_libm_to_two_ulp_over_the_whole_range() {
        let mut rng = SeededRng::new(7);
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            // Uniform over [−708, 0], plus a dense sample of [−1, 0] and the exact ends.
            let x = match i {
                0 => 0.0,
                1 => -708.0,
                2 => -f64::MIN_POSITIVE,
                _ if i % 2 == 0 => -708.0 * rng.unit(),
                _ => -rng.unit(),
            };
            worst = worst.max(ulps(exp_nonpositive(x), libm::exp(x)));
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        // Half-way points of the reduction (x = (k + ½) ln 2) and the integers.
        for k in 0..1000 {
            for x in [
                -(k as f64 + 0.5) * core::f64::consts::LN_2,
                -(k as f64) * 0.7,
            ] {
                assert!(ulps(exp_nonpositive(x), libm::exp(x)) <= 2.0, "x = {x}");
            }
        }
    }

    #[test]
    fn exp_clamps_outside_its_domain() {
        assert_eq!(exp_nonpositive(-1e300), exp_nonpositive(-708.0));
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), exp_nonpositive(-708.0));
        assert!(exp_nonpositive(-708.0) > 0.0);
        // Positive inputs are outside the contract: clamped to 0, never garbage.
        assert_eq!(exp_nonpositive(3.0), 1.0);
    }

    #[test]
    fn log_mean_exp_equals_the_direct_formula() {
        let mut rng = SeededRng::new(11);
        for m in 1..40 {
            let terms: Vec<f64> = (0..m).map(|_| -30.0 * rng.unit() - 5.0).collect();
            let direct = libm::log(terms.iter().map(|&t| libm::exp(t)).sum::<f64>() / m as f64);
            let got = log_mean_exp(&mut terms.clone());
            assert!(
                (got - direct).abs() < 1e-13 * direct.abs().max(1.0),
                "m = {m}"
            );
        }
        // Far below underflow of the direct formula: shift invariance.
        let mut terms = [-5000.0, -5001.0, -5003.0];
        let mut shifted = [0.0, -1.0, -3.0];
        let far = log_mean_exp(&mut terms);
        assert!((far - (log_mean_exp(&mut shifted) - 5000.0)).abs() < 1e-9);
    }

    #[test]
    fn log_mean_exp_edge_cases() {
        assert_eq!(log_mean_exp(&mut []), f64::NEG_INFINITY);
        assert_eq!(log_mean_exp(&mut [f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
        assert_eq!(log_mean_exp(&mut [f64::NAN, f64::NAN]), f64::NEG_INFINITY);
        assert_eq!(log_mean_exp(&mut [0.0, f64::INFINITY]), f64::INFINITY);
        // A NaN among finite terms is left out of the sum (it still counts in M).
        let with_nan = log_mean_exp(&mut [0.0, f64::NAN]);
        assert!((with_nan - libm::log(0.5)).abs() < 1e-15);
        // One term: the term itself.
        assert!((log_mean_exp(&mut [-3.25]) + 3.25).abs() < 1e-15);
    }
}
