//! Rotation of a camera from feature tracks alone, for scenes seen under (nearly) pure
//! rotation such as the Event Camera Dataset's `*_rotation` sequences: the bearings of each
//! track at two times are related by `b₁ = R₀₁ᵀ b₀`, and `R₀₁` is the orthogonal Procrustes
//! (Kabsch) solution over all tracks, re-solved once without the pairs whose angular residual
//! exceeds three times the median (tracker jumps). `no_std`.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// The rotation `R₀₁` (camera at time 0 → camera at time 1, as a body-to-reference rotation:
/// `v₀ = R₀₁ v₁`) from pairs of unit bearings `(b₀, b₁)`; `None` for fewer than 3 pairs or a
/// degenerate configuration. `scratch` holds one residual per pair (length ≥ pairs).
pub fn rotation_from_bearings(
    pairs: &[(Vector3<f64>, Vector3<f64>)],
    scratch: &mut [f64],
) -> Option<Rotation3<f64>> {
    if pairs.len() < 3 {
        return None;
    }
    let solve = |keep: &dyn Fn(usize) -> bool| -> Option<Rotation3<f64>> {
        let mut h = Matrix3::zeros();
        let mut n = 0;
        for (i, (b0, b1)) in pairs.iter().enumerate() {
            if keep(i) {
                h += b1 * b0.transpose();
                n += 1;
            }
        }
        if n < 3 {
            return None;
        }
        let svd = h.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let mut d = Matrix3::identity();
        if (vt.transpose() * u.transpose()).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        // max Σ b0ᵀ R b1  ⇒  R = V D Uᵀ for H = Σ b1 b0ᵀ = U S Vᵀ.
        Some(Rotation3::from_matrix(
            &(vt.transpose() * d * u.transpose()),
        ))
    };
    let r = solve(&|_| true)?;
    let res = &mut scratch[..pairs.len()];
    for (e, (b0, b1)) in res.iter_mut().zip(pairs) {
        *e = (r * b1 - b0).norm();
    }
    let mut sorted_median = {
        // Median by selection on a copy-free pass: partial sort of the scratch slice.
        res.sort_unstable_by(|a, b| a.total_cmp(b));
        res[res.len() / 2]
    };
    if sorted_median.is_nan() || sorted_median <= 0.0 {
        sorted_median = f64::MIN_POSITIVE;
    }
    let limit = 3.0 * sorted_median;
    solve(&|i| {
        let (b0, b1) = &pairs[i];
        (r * b1 - b0).norm() <= limit
    })
    .or(Some(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    #[test]
    fn recovers_a_rotation_despite_outliers() {
        let mut rng = SeededRng::new(2);
        let r01 = Rotation3::from_euler_angles(0.05, -0.1, 0.2);
        let mut pairs = alloc::vec::Vec::new();
        for i in 0..60 {
            let b0 = Vector3::new(rng.unit() - 0.5, rng.unit() - 0.5, 1.0).normalize();
            let mut b1 = r01.inverse() * b0;
            if i % 10 == 0 {
                b1 = Vector3::new(rng.unit() - 0.5, rng.unit() - 0.5, 1.0).normalize();
            }
            pairs.push((b0, b1));
        }
        let mut scratch = [0.0; 60];
        let r = rotation_from_bearings(&pairs, &mut scratch).unwrap();
        let err = nalgebra::UnitQuaternion::from_rotation_matrix(&(r.inverse() * r01)).angle();
        assert!(err < 1e-3, "{err}");
        assert!(rotation_from_bearings(&pairs[..2], &mut scratch).is_none());
    }
}
