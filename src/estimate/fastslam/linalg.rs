//! Small fixed-size linear algebra the filters need, written out for 2×2 and 3×3 so that the
//! hot loops stay branch-light and allocation-free: Cholesky factors, symmetric inverses,
//! Gaussian log-densities and a square root of a positive *semi*-definite 3×3 covariance (the
//! unicycle's one-step motion noise is singular: it never moves the robot sideways).

use nalgebra::{Matrix2, Matrix3, Vector2};

/// `ln(2π)`.
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// `(m + mᵀ) / 2`.
#[inline]
pub(crate) fn sym2(m: &Matrix2<f64>) -> Matrix2<f64> {
    let o = 0.5 * (m[(0, 1)] + m[(1, 0)]);
    Matrix2::new(m[(0, 0)], o, o, m[(1, 1)])
}

/// `(m + mᵀ) / 2`.
#[inline]
pub(crate) fn sym3(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// Lower Cholesky factor of a symmetric 2×2 matrix, `None` unless it is positive definite
/// (pivots must exceed a tiny multiple of the diagonal, so round-off cannot pass for definite).
#[inline]
pub(crate) fn chol2(m: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let a = m[(0, 0)];
    let scale = a.abs().max(m[(1, 1)].abs());
    let tiny = 1e-14 * scale;
    if a.is_nan() || a <= tiny {
        return None;
    }
    let l00 = libm::sqrt(a);
    let l10 = m[(1, 0)] / l00;
    let d = m[(1, 1)] - l10 * l10;
    if d.is_nan() || d <= tiny {
        return None;
    }
    Some(Matrix2::new(l00, 0.0, l10, libm::sqrt(d)))
}

/// Whether [`chol2`] accepts `m`, tested without its square roots: the same two pivot
/// conditions, `m₀₀ > τ` and `m₁₁ − m₁₀²/m₀₀ > τ` (`τ` as in [`chol2`]), the second multiplied
/// by `m₀₀ > 0` as `m₀₀m₁₁ − m₁₀² > τ·m₀₀`. The two can disagree only where the second pivot is
/// within round-off of `τ` (a matrix singular to about 14 digits either way); where the
/// products overflow or underflow, [`chol2`] itself decides.
#[inline]
pub(crate) fn is_pd2(m: &Matrix2<f64>) -> bool {
    let a = m[(0, 0)];
    let scale = a.abs().max(m[(1, 1)].abs());
    let tiny = 1e-14 * scale;
    if a.is_nan() || a <= tiny {
        return false;
    }
    let schur = a * m[(1, 1)] - m[(1, 0)] * m[(1, 0)];
    let bound = tiny * a;
    // Overflow, underflow or an exact zero: let the factorisation decide.
    if schur.is_normal() && bound.is_normal() {
        schur > bound
    } else {
        chol2(m).is_some()
    }
}

/// Inverse of a symmetric positive-definite 2×2 matrix (checked as by Cholesky, [`is_pd2`]).
#[inline]
pub(crate) fn inv2_spd(m: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    if !is_pd2(m) {
        return None;
    }
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let o = -0.5 * (m[(0, 1)] + m[(1, 0)]) / det;
    Some(Matrix2::new(m[(1, 1)] / det, o, o, m[(0, 0)] / det))
}

/// `(vᵀ s⁻¹ v, det s)` for a symmetric positive-definite 2×2 `s`; `None` otherwise.
#[inline]
pub(crate) fn mahalanobis2(v: &Vector2<f64>, s: &Matrix2<f64>) -> Option<(f64, f64)> {
    let l = chol2(s)?;
    // Solve L y = v; then vᵀ S⁻¹ v = |y|².
    let y0 = v[0] / l[(0, 0)];
    let y1 = (v[1] - l[(1, 0)] * y0) / l[(1, 1)];
    let d = l[(0, 0)] * l[(1, 1)];
    Some((y0 * y0 + y1 * y1, d * d))
}

/// `ln N(v; 0, s)` for a symmetric positive-definite 2×2 `s`; `None` otherwise.
#[cfg(test)]
pub(crate) fn log_gauss2(v: &Vector2<f64>, s: &Matrix2<f64>) -> Option<f64> {
    let (m, det) = mahalanobis2(v, s)?;
    Some(-0.5 * m - LN_2PI - 0.5 * libm::log(det))
}

/// A sum of 2-D Gaussian log-densities with one logarithm for many terms: the determinants
/// are multiplied and their product's logarithm taken only when it leaves `[1e-150, 1e150]`
/// (and at the end), so the result equals the sum of [`log_gauss2`] terms to round-off.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LogGaussSum {
    quadratic: f64,
    det_product: f64,
    log_dets: f64,
    terms: u32,
}

impl LogGaussSum {
    pub(crate) fn new() -> Self {
        LogGaussSum {
            quadratic: 0.0,
            det_product: 1.0,
            log_dets: 0.0,
            terms: 0,
        }
    }

    /// Adds `ln N(v; 0, s)`; `false` (and nothing added) if `s` is not positive definite.
    #[inline]
    pub(crate) fn add(&mut self, v: &Vector2<f64>, s: &Matrix2<f64>) -> bool {
        let Some((m, det)) = mahalanobis2(v, s) else {
            return false;
        };
        self.add_terms(m, det);
        true
    }

    /// Adds the term of [`mahalanobis2`]'s `(vᵀ s⁻¹ v, det s)`.
    #[inline]
    pub(crate) fn add_terms(&mut self, m: f64, det: f64) {
        self.quadratic += m;
        self.det_product *= det;
        self.terms += 1;
        if !(1e-150..=1e150).contains(&self.det_product) {
            self.log_dets += libm::log(self.det_product);
            self.det_product = 1.0;
        }
    }

    /// The sum.
    #[inline]
    pub(crate) fn total(&self) -> f64 {
        -0.5 * self.quadratic
            - LN_2PI * f64::from(self.terms)
            - 0.5 * (self.log_dets + libm::log(self.det_product))
    }
}

/// A factor `A` with `A Aᵀ = m` for a symmetric positive semi-definite 3×3 `m`, by an LDLᵀ
/// decomposition that treats pivots below `1e-12 ×` the largest diagonal entry as zero (their
/// columns carry no variance). Negative pivots from round-off are clamped to zero too.
pub(crate) fn psd_factor3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let scale = m[(0, 0)].abs().max(m[(1, 1)].abs()).max(m[(2, 2)].abs());
    let tiny = 1e-12 * scale;
    let mut l = Matrix3::<f64>::identity();
    let mut d = [0.0f64; 3];
    for j in 0..3 {
        let mut dj = m[(j, j)];
        for k in 0..j {
            dj -= l[(j, k)] * l[(j, k)] * d[k];
        }
        if dj > tiny {
            d[j] = dj;
            for i in j + 1..3 {
                let mut s = m[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)] * d[k];
                }
                l[(i, j)] = s / dj;
            }
        } else {
            d[j] = 0.0;
            for i in j + 1..3 {
                l[(i, j)] = 0.0;
            }
        }
    }
    let mut a = l;
    for (j, dj) in d.iter().enumerate() {
        let s = libm::sqrt(*dj);
        for i in 0..3 {
            a[(i, j)] *= s;
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_inverse_and_density_agree_with_hand_values() {
        let s = Matrix2::new(4.0, 2.0, 2.0, 3.0);
        let l = chol2(&s).unwrap();
        assert!((l * l.transpose() - s).norm() < 1e-12);
        let inv = inv2_spd(&s).unwrap();
        assert!((inv * s - Matrix2::identity()).norm() < 1e-12);
        // det = 8, v = (1, 1): vᵀS⁻¹v = (3 - 4 + 4) / 8 = 3/8.
        let lp = log_gauss2(&Vector2::new(1.0, 1.0), &s).unwrap();
        let want = -0.5 * 0.375 - LN_2PI - 0.5 * libm::log(8.0);
        assert!((lp - want).abs() < 1e-12, "{lp} {want}");
        assert!(chol2(&Matrix2::new(1.0, 2.0, 2.0, 1.0)).is_none());
        assert!(chol2(&Matrix2::new(0.0, 0.0, 0.0, 1.0)).is_none());
        assert!(chol2(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn definiteness_test_agrees_with_cholesky() {
        let mut rng = crate::rng::SeededRng::new(11);
        let mut both = [0usize; 2];
        for k in 0..200_000 {
            // Entries over many magnitudes, about half of the matrices indefinite, some
            // singular, some with non-finite entries.
            let scale = libm::pow(10.0, (k % 41) as f64 - 20.0);
            let a = (rng.unit() * 2.0 - 0.2) * scale;
            let c = (rng.unit() * 2.0 - 0.2) * scale;
            let b = match k % 97 {
                0 => libm::sqrt(a.abs() * c.abs()),
                1 => f64::NAN,
                2 => f64::INFINITY,
                _ => (rng.unit() * 2.0 - 1.0) * scale,
            };
            let m = Matrix2::new(a, b, b, c);
            let want = chol2(&m).is_some();
            assert_eq!(is_pd2(&m), want, "{m}");
            both[usize::from(want)] += 1;
        }
        assert!(both[0] > 50_000 && both[1] > 50_000, "{both:?}");
        for m in [
            Matrix2::new(1e300, 1e299, 1e299, 1e300),
            Matrix2::new(1e300, 1e300, 1e300, 1e300),
            Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0),
            Matrix2::new(1.0, 0.0, 0.0, f64::INFINITY),
            Matrix2::new(1e-300, 0.0, 0.0, 1e-300),
        ] {
            assert_eq!(is_pd2(&m), chol2(&m).is_some(), "{m}");
        }
    }

    #[test]
    fn summed_densities_equal_the_sum_of_densities() {
        let mut acc = LogGaussSum::new();
        let mut want = 0.0;
        let mut rng = crate::rng::SeededRng::new(2);
        for k in 0..500 {
            // Determinants from 1e-12 to 1e12, so the product leaves the window both ways.
            let scale = libm::pow(10.0, (k % 25) as f64 - 12.0);
            let s = Matrix2::new(2.0 * scale, 0.3 * scale, 0.3 * scale, scale);
            let v = Vector2::new(rng.normal(), rng.normal()) * libm::sqrt(scale);
            assert!(acc.add(&v, &s));
            want += log_gauss2(&v, &s).unwrap();
        }
        assert!(
            (acc.total() - want).abs() < 1e-8 * want.abs(),
            "{} {want}",
            acc.total()
        );
        assert!(!acc.add(&Vector2::zeros(), &Matrix2::zeros()));
        assert_eq!(LogGaussSum::new().total(), 0.0);
    }

    #[test]
    fn psd_factor_reproduces_singular_and_regular_matrices() {
        // The unicycle's one-step noise: rank 2.
        let fu = nalgebra::Matrix3x2::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.1);
        let q = fu * Matrix2::new(1.0, 0.0, 0.0, 0.3) * fu.transpose();
        let a = psd_factor3(&q);
        assert!((a * a.transpose() - q).norm() < 1e-14);
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let a = psd_factor3(&m);
        assert!((a * a.transpose() - m).norm() < 1e-12);
        assert_eq!(psd_factor3(&Matrix3::zeros()), Matrix3::zeros());
    }
}
