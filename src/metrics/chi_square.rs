//! The chi-square distribution: CDF and quantiles, for the confidence bounds of NEES tests.
//! `no_std` (regularised incomplete gamma function by series and continued fraction, as in
//! Numerical Recipes §6.2; quantiles by bisection to full precision).

/// `P(a, x)`, the regularised lower incomplete gamma function, for `a > 0`, `x ≥ 0`.
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if a.is_nan() || a <= 0.0 || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if x.is_infinite() {
        return 1.0;
    }
    let log_prefactor = -x + a * libm::log(x) - libm::lgamma(a);
    if x < a + 1.0 {
        // Series: γ(a, x) = e^{-x} x^a Σ x^n / (a (a+1) … (a+n)).
        let (mut ap, mut term) = (a, 1.0 / a);
        let mut sum = term;
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum * libm::exp(log_prefactor)).min(1.0)
    } else {
        // Continued fraction for Q(a, x) (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - libm::exp(log_prefactor) * h).max(0.0)
    }
}

/// CDF of the chi-square distribution with `dof` degrees of freedom at `x`.
pub fn chi_square_cdf(x: f64, dof: f64) -> f64 {
    regularized_gamma_p(0.5 * dof, 0.5 * x)
}

/// The `p`-quantile of the chi-square distribution with `dof` degrees of freedom
/// (`0 < p < 1`, `dof > 0`; NaN otherwise).
pub fn chi_square_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0 && dof.is_finite()) {
        return f64::NAN;
    }
    let mut hi = dof.max(1.0);
    while chi_square_cdf(hi, dof) < p {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if chi_square_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_closed_forms() {
        // dof 2: CDF 1 − e^{−x/2}, quantile −2 ln(1 − p).
        for p in [0.025, 0.5, 0.95, 0.975, 0.999] {
            let q = chi_square_quantile(p, 2.0);
            assert!((q + 2.0 * libm::log(1.0 - p)).abs() < 1e-9, "{p} {q}");
        }
        // dof 1: CDF erf(√(x/2)).
        for x in [0.01, 0.5, 3.841_458_820_694_124, 12.0] {
            let want = libm::erf(libm::sqrt(0.5 * x));
            assert!((chi_square_cdf(x, 1.0) - want).abs() < 1e-12, "{x}");
        }
        assert!((chi_square_quantile(0.95, 1.0) - 3.841_458_820_694_124).abs() < 1e-9);
        // dof 4: CDF 1 − e^{−x/2}(1 + x/2).
        for x in [0.3, 4.0, 11.0, 30.0] {
            let want = 1.0 - libm::exp(-0.5 * x) * (1.0 + 0.5 * x);
            assert!((chi_square_cdf(x, 4.0) - want).abs() < 1e-12, "{x}");
        }
    }

    #[test]
    fn reproduces_paper_003s_nees_interval() {
        // 50 Monte-Carlo runs of a 3-DoF pose: the average NEES lies in
        // [χ²_{150}(0.025), χ²_{150}(0.975)] / 50 = [2.36, 3.72] with 95% probability (Fig. 3).
        let lo = chi_square_quantile(0.025, 150.0) / 50.0;
        let hi = chi_square_quantile(0.975, 150.0) / 50.0;
        assert!(
            (lo - 2.36).abs() < 0.005 && (hi - 3.72).abs() < 0.005,
            "{lo} {hi}"
        );
    }
}
