//! Trajectory error: position RMSE, heading RMSE and the normalised estimation error squared
//! (NEES) with its chi-square confidence bounds. Generic over the dimension (`D = 2` for a
//! planar position, 3 for a 3-D one, 3 for a planar pose `[x, y, θ]` in the NEES).

use core::fmt;

use nalgebra::{SMatrix, SVector};

use super::chi_square::chi_square_quantile;

/// Why a metric could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MetricsError {
    /// The two sequences differ in length.
    LengthMismatch {
        /// Estimates given.
        estimates: usize,
        /// Ground-truth values given.
        truth: usize,
    },
    /// Nothing to average.
    Empty,
}

impl fmt::Display for MetricsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MetricsError::LengthMismatch { estimates, truth } => {
                write!(
                    f,
                    "{estimates} estimates against {truth} ground-truth values"
                )
            }
            MetricsError::Empty => f.write_str("no values"),
        }
    }
}

impl core::error::Error for MetricsError {}

fn check(estimates: usize, truth: usize) -> Result<(), MetricsError> {
    if estimates != truth {
        return Err(MetricsError::LengthMismatch { estimates, truth });
    }
    if estimates == 0 {
        return Err(MetricsError::Empty);
    }
    Ok(())
}

/// `√(mean_k |p̂_k − p_k|²)` over every state given (the whole trajectory, the initial state
/// included if the caller includes it).
pub fn position_rmse<const D: usize>(
    estimates: &[SVector<f64, D>],
    truth: &[SVector<f64, D>],
) -> Result<f64, MetricsError> {
    check(estimates.len(), truth.len())?;
    let sum: f64 = estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t).norm_squared())
        .sum();
    Ok(libm::sqrt(sum / estimates.len() as f64))
}

/// `a` wrapped to `[-π, π)`.
fn wrap(a: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    a - TAU * libm::floor((a + PI) / TAU)
}

/// `√(mean_k wrap(θ̂_k − θ_k)²)`, radians, the differences wrapped to `[-π, π)`.
pub fn angle_rmse(estimates: &[f64], truth: &[f64]) -> Result<f64, MetricsError> {
    check(estimates.len(), truth.len())?;
    let sum: f64 = estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| {
            let d = wrap(e - t);
            d * d
        })
        .sum();
    Ok(libm::sqrt(sum / estimates.len() as f64))
}

/// NEES `ε = eᵀ P⁻¹ e` of one estimate with error `e` and covariance `P` (paper 003, Eq. 28);
/// `None` if `P` is not positive definite. For a consistent estimator `ε ~ χ²(D)`.
pub fn nees<const D: usize>(error: &SVector<f64, D>, cov: &SMatrix<f64, D, D>) -> Option<f64> {
    let chol = cov.cholesky()?;
    let y = chol.l().solve_lower_triangular(error)?;
    Some(y.norm_squared())
}

/// The two-sided confidence interval of the mean of `runs` independent NEES values of a
/// `dof`-dimensional consistent estimator: `[χ²_{dof·runs}((1 − c)/2), χ²_{dof·runs}((1 + c)/2)]
/// / runs`. For `dof = 3`, `runs = 50`, `c = 0.95`: `[2.36, 3.72]` (paper 003, §5.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeesBounds {
    /// Lower bound of the mean NEES.
    pub lower: f64,
    /// Upper bound of the mean NEES.
    pub upper: f64,
}

impl NeesBounds {
    /// The bounds for `dof` dimensions, `runs` Monte-Carlo runs, confidence `confidence`.
    pub fn new(dof: usize, runs: usize, confidence: f64) -> NeesBounds {
        let k = (dof * runs) as f64;
        let n = runs as f64;
        NeesBounds {
            lower: chi_square_quantile(0.5 * (1.0 - confidence), k) / n,
            upper: chi_square_quantile(0.5 * (1.0 + confidence), k) / n,
        }
    }

    /// Whether `mean_nees` lies within the bounds.
    pub fn contains(&self, mean_nees: f64) -> bool {
        (self.lower..=self.upper).contains(&mean_nees)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector2, Vector3};

    #[test]
    fn rmse_by_hand() {
        let est = [Vector2::new(0.0, 0.0), Vector2::new(3.0, 4.0)];
        let truth = [Vector2::new(0.0, 0.0), Vector2::new(0.0, 0.0)];
        // errors 0 and 5: √(25 / 2).
        assert!((position_rmse(&est, &truth).unwrap() - libm::sqrt(12.5)).abs() < 1e-12);
        assert_eq!(
            position_rmse(&est, &truth[..1]),
            Err(MetricsError::LengthMismatch {
                estimates: 2,
                truth: 1
            })
        );
        let pi = core::f64::consts::PI;
        let r = angle_rmse(&[pi - 0.1, 0.0], &[-pi + 0.1, 0.0]).unwrap();
        assert!((r - libm::sqrt(0.04 / 2.0)).abs() < 1e-12);
        assert_eq!(angle_rmse(&[], &[]), Err(MetricsError::Empty));
    }

    #[test]
    fn nees_of_gaussian_errors_averages_the_dimension() {
        let cov = Matrix3::new(4.0, 1.0, 0.0, 1.0, 2.0, 0.3, 0.0, 0.3, 0.5);
        let l = cov.cholesky().unwrap().l();
        let mut rng = crate::rng::SeededRng::new(11);
        let runs = 20_000;
        let mean: f64 = (0..runs)
            .map(|_| {
                let e = l * Vector3::new(rng.normal(), rng.normal(), rng.normal());
                nees(&e, &cov).unwrap()
            })
            .sum::<f64>()
            / runs as f64;
        assert!((mean - 3.0).abs() < 0.06, "{mean}");
        assert_eq!(nees(&Vector3::zeros(), &Matrix3::zeros()), None);
        let b = NeesBounds::new(3, 50, 0.95);
        assert!(
            b.contains(3.0) && !b.contains(2.3) && !b.contains(3.8),
            "{b:?}"
        );
    }
}
