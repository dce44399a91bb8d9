//! Errors of 3-D trajectories against ground truth: position RMSE, orientation RMSE, absolute
//! trajectory error after a least-squares rigid alignment (Umeyama 1991 / Horn 1987), the
//! normalised estimation error squared (NEES) with its χ² bounds, and the interpolation that
//! pairs an estimate with the ground truth at its time. `no_std`.
//!
//! Conventions: poses are body → world ([`Pose`]); the orientation error of an estimate `q̂`
//! against `q` is the angle of `q⁻¹ q̂`; RMSEs are over matched pairs.

use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::event::{Pose, Timestamp};

/// The ground-truth pose at `t`, linearly interpolated in position and spherically in
/// orientation between the samples around it; `None` outside the trajectory's span.
/// `trajectory` must be sorted by time.
pub fn interpolate(trajectory: &[Pose], t: Timestamp) -> Option<Pose> {
    let k = trajectory.partition_point(|p| p.t < t);
    let after = trajectory.get(k)?;
    if after.t == t {
        return Some(*after);
    }
    let before = trajectory.get(k.checked_sub(1)?)?;
    let f = (t - before.t).as_secs_f64() / (after.t - before.t).as_secs_f64();
    let q = before
        .orientation
        .try_slerp(&after.orientation, f, 1e-12)
        .unwrap_or(before.orientation);
    Some(Pose::new(t, before.position.lerp(&after.position, f), q))
}

/// Pairs every estimate with the interpolated ground truth at its time (estimates outside the
/// ground truth's span are dropped).
pub fn associate(estimate: &[Pose], truth: &[Pose]) -> Vec<(Pose, Pose)> {
    estimate
        .iter()
        .filter_map(|e| interpolate(truth, e.t).map(|g| (*e, g)))
        .collect()
}

/// Root-mean-square position error, m.
pub fn position_rmse(pairs: &[(Pose, Pose)]) -> f64 {
    rms(pairs
        .iter()
        .map(|(e, g)| (e.position - g.position).norm_squared()))
}

/// Root-mean-square orientation error, degrees.
pub fn orientation_rmse_deg(pairs: &[(Pose, Pose)]) -> f64 {
    rms(pairs.iter().map(|(e, g)| {
        let a = orientation_error(&e.orientation, &g.orientation);
        a * a
    }))
    .to_degrees()
}

/// Angle of `truth⁻¹ · estimate`, radians (robust near zero).
pub fn orientation_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    let d = truth.inverse() * estimate;
    2.0 * libm::atan2(d.imag().norm(), d.w.abs())
}

fn rms(sq: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = sq.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        libm::sqrt(s / n as f64)
    }
}

/// A similarity transform `x ↦ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment {
    /// Rotation.
    pub rotation: Rotation3<f64>,
    /// Translation, m.
    pub translation: Vector3<f64>,
    /// Scale (1 for a rigid alignment).
    pub scale: f64,
}

impl Alignment {
    /// Applies the transform to a point.
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * x * self.scale + self.translation
    }
}

/// The least-squares alignment taking `from` onto `to` (Umeyama 1991: SVD of the
/// cross-covariance with the reflection guard; the closed form Horn's quaternion method also
/// gives), with scale if `with_scale`. `None` for fewer than 3 points or a degenerate set.
pub fn umeyama(from: &[Vector3<f64>], to: &[Vector3<f64>], with_scale: bool) -> Option<Alignment> {
    let n = from.len().min(to.len());
    if n < 3 {
        return None;
    }
    let inv = 1.0 / n as f64;
    let mu_a = from[..n].iter().sum::<Vector3<f64>>() * inv;
    let mu_b = to[..n].iter().sum::<Vector3<f64>>() * inv;
    let mut cov = Matrix3::zeros();
    let mut var_a = 0.0;
    for (a, b) in from[..n].iter().zip(&to[..n]) {
        let (da, db) = (a - mu_a, b - mu_b);
        cov += db * da.transpose();
        var_a += da.norm_squared();
    }
    cov *= inv;
    var_a *= inv;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut s = Matrix3::identity();
    if u.determinant() * vt.determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * vt;
    let scale = if with_scale {
        if var_a <= 0.0 {
            return None;
        }
        (Matrix3::from_diagonal(&svd.singular_values) * s).trace() / var_a
    } else {
        1.0
    };
    let rotation = Rotation3::from_matrix(&r);
    Some(Alignment {
        rotation,
        translation: mu_b - rotation * mu_a * scale,
        scale,
    })
}

/// Absolute trajectory error: position RMSE (m) after the rigid least-squares alignment of the
/// estimated positions onto the true ones.
pub fn ate_rmse(pairs: &[(Pose, Pose)]) -> f64 {
    let from: Vec<Vector3<f64>> = pairs.iter().map(|(e, _)| e.position).collect();
    let to: Vec<Vector3<f64>> = pairs.iter().map(|(_, g)| g.position).collect();
    match umeyama(&from, &to, false) {
        Some(a) => rms(from
            .iter()
            .zip(&to)
            .map(|(x, y)| (a.apply(x) - y).norm_squared())),
        None => f64::NAN,
    }
}

/// `eᵀ P⁻¹ e` for an error `e` with covariance `P` (any dimension); `None` if `P` is singular.
pub fn nees(error: &DVector<f64>, covariance: &DMatrix<f64>) -> Option<f64> {
    let chol = covariance.clone().cholesky()?;
    let x = chol.solve(error);
    Some(error.dot(&x))
}

/// Standard normal quantile (Acklam's rational approximation, |error| < 1.2·10⁻⁹).
#[allow(clippy::excessive_precision)] // the published coefficients, as published
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail(libm::sqrt(-2.0 * libm::log(p)))
    } else if p > 1.0 - 0.02425 {
        -tail(libm::sqrt(-2.0 * libm::log(1.0 - p)))
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Quantile of χ² with `dof` degrees of freedom (Wilson–Hilferty cube-root approximation:
/// relative error < 1 % at the 2.5 % and 97.5 % points for dof ≥ 30, the range of averaged
/// NEES bounds; it degrades at the lower tail of small dof, −16 % at dof 3).
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    let z = normal_quantile(p);
    let a = 2.0 / (9.0 * dof);
    let c = 1.0 - a + z * libm::sqrt(a);
    dof * c * c * c
}

/// The two-sided `confidence` bounds of the average NEES over `runs` independent runs of a
/// `dof`-dimensional error: `χ²_{dof·runs}(α/2, 1 − α/2) / runs` (Bar-Shalom et al. 2001,
/// §5.4.2). A consistent filter's average NEES lies inside with that probability.
pub fn nees_bounds(dof: usize, runs: usize, confidence: f64) -> (f64, f64) {
    let k = (dof * runs.max(1)) as f64;
    let alpha = 1.0 - confidence;
    (
        chi2_quantile(alpha / 2.0, k) / runs.max(1) as f64,
        chi2_quantile(1.0 - alpha / 2.0, k) / runs.max(1) as f64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tables() {
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-6);
        assert!((normal_quantile(0.01) + 2.326348).abs() < 1e-6);
        // χ²₃ 97.5 %: 9.348; χ²₃₀: 16.791 and 46.979 (tables).
        assert!((chi2_quantile(0.025, 30.0) - 16.791).abs() < 0.1);
        assert!((chi2_quantile(0.975, 30.0) - 46.979).abs() < 0.1);
        assert!((chi2_quantile(0.975, 3.0) - 9.348).abs() < 0.05);
        let (lo, hi) = nees_bounds(3, 10, 0.95);
        // χ²₃₀ / 10: 1.679, 4.698.
        assert!(
            (lo - 1.679).abs() < 0.01 && (hi - 4.698).abs() < 0.01,
            "{lo} {hi}"
        );
    }

    #[test]
    fn umeyama_recovers_a_similarity_and_ate_is_zero_after_it() {
        let r = Rotation3::from_euler_angles(0.3, -0.2, 1.0);
        let t = Vector3::new(1.0, -2.0, 0.5);
        let pts: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let f = i as f64;
                Vector3::new(libm::sin(f), libm::cos(0.7 * f), 0.1 * f)
            })
            .collect();
        let moved: Vec<Vector3<f64>> = pts.iter().map(|p| r * p * 2.0 + t).collect();
        let a = umeyama(&pts, &moved, true).unwrap();
        assert!((a.scale - 2.0).abs() < 1e-9);
        assert!((a.translation - t).norm() < 1e-9);
        let rigid: Vec<Vector3<f64>> = pts.iter().map(|p| r * p + t).collect();
        let pairs: Vec<(Pose, Pose)> = pts
            .iter()
            .zip(&rigid)
            .enumerate()
            .map(|(i, (a, b))| {
                let q = UnitQuaternion::identity();
                (
                    Pose::new(Timestamp(i as i64), *a, q),
                    Pose::new(Timestamp(i as i64), *b, q),
                )
            })
            .collect();
        assert!(ate_rmse(&pairs) < 1e-9);
        assert!(position_rmse(&pairs) > 0.5);
        assert_eq!(orientation_rmse_deg(&pairs), 0.0);
    }

    #[test]
    fn interpolation_and_nees() {
        let a = Pose::new(Timestamp(0), Vector3::zeros(), UnitQuaternion::identity());
        let b = Pose::new(
            Timestamp(10),
            Vector3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2),
        );
        let m = interpolate(&[a, b], Timestamp(5)).unwrap();
        assert!((m.position.x - 0.5).abs() < 1e-12);
        assert!(
            (orientation_error(&m.orientation, &UnitQuaternion::identity()) - 0.1).abs() < 1e-12
        );
        assert!(interpolate(&[a, b], Timestamp(11)).is_none());
        let e = DVector::from_vec(alloc::vec![1.0, 2.0]);
        let p = DMatrix::from_diagonal(&DVector::from_vec(alloc::vec![1.0, 4.0]));
        assert!((nees(&e, &p).unwrap() - 2.0).abs() < 1e-12);
    }
}
