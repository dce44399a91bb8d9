//! One landmark's Gaussian estimate and its EKF update — the per-particle, per-landmark filter
//! of FastSLAM (conditioned on the particle's pose, every landmark is estimated independently).
//! The H∞ alternative is in [`super::hinf`].

use nalgebra::{Matrix2, Vector2, Vector3};

use super::linalg::{inv2_spd, is_pd2, sym2};
use super::model::{Observation, landmark_from_observation, predict_observation};

/// A landmark estimate: mean position (m) and its 2×2 covariance (m²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landmark {
    /// Mean `[x, y]`.
    pub mean: Vector2<f64>,
    /// Covariance, symmetric positive definite.
    pub cov: Matrix2<f64>,
}

impl Landmark {
    /// The estimate after a landmark's first observation from `pose`: the inverted observation
    /// as mean, and the observation noise mapped into the plane, `G_m⁻¹ R G_m⁻ᵀ`, as covariance.
    /// `None` if the range is too small for the mapping to be defined.
    pub fn initialise(
        pose: &Vector3<f64>,
        obs: &Observation,
        obs_cov: &Matrix2<f64>,
    ) -> Option<Landmark> {
        let mean = landmark_from_observation(pose, obs);
        let p = predict_observation(pose, &mean)?;
        let g_inv = p.g_m.try_inverse()?;
        let cov = sym2(&(g_inv * obs_cov * g_inv.transpose()));
        Some(Landmark { mean, cov })
    }
}

/// EKF measurement update of a landmark, in Kalman form: `S = H P Hᵀ + R`, `K = P Hᵀ S⁻¹`,
/// `x⁺ = x + K ν`, `P⁺ = P − K S Kᵀ` (symmetrised). `h` is `G_m` at the current estimate,
/// `innovation` is `z − h(x)` (bearing wrapped). `None` if `S` is not positive definite or
/// `P⁺` is not (round-off on a nearly singular update).
pub fn ekf_update(
    lm: &Landmark,
    h: &Matrix2<f64>,
    innovation: &Vector2<f64>,
    obs_cov: &Matrix2<f64>,
) -> Option<Landmark> {
    let pht = lm.cov * h.transpose();
    let s = h * pht + obs_cov;
    let k = pht * inv2_spd(&s)?;
    let cov = sym2(&(lm.cov - k * pht.transpose()));
    if !is_pd2(&cov) {
        return None;
    }
    Some(Landmark {
        mean: lm.mean + k * innovation,
        cov,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A case worked by hand: P = diag(4, 1), H = I, R = diag(1, 1), ν = (1, 2).
    /// S = diag(5, 2), K = diag(4/5, 1/2), x⁺ = x + (0.8, 1.0), P⁺ = diag(0.8, 0.5).
    #[test]
    fn ekf_update_matches_a_hand_computed_case() {
        let lm = Landmark {
            mean: Vector2::new(10.0, -3.0),
            cov: Matrix2::new(4.0, 0.0, 0.0, 1.0),
        };
        let out = ekf_update(
            &lm,
            &Matrix2::identity(),
            &Vector2::new(1.0, 2.0),
            &Matrix2::identity(),
        )
        .unwrap();
        assert!((out.mean - Vector2::new(10.8, -2.0)).norm() < 1e-12);
        assert!((out.cov - Matrix2::new(0.8, 0.0, 0.0, 0.5)).norm() < 1e-12);
    }

    /// A correlated case worked by hand: P = [[2, 1], [1, 2]], H = [[1, 0], [0, 2]],
    /// R = diag(1, 4), ν = (1, −1).
    /// P Hᵀ = [[2, 2], [1, 4]]; S = H P Hᵀ + R = [[3, 2], [2, 12]], det 32,
    /// S⁻¹ = [[12, −2], [−2, 3]] / 32; K = P Hᵀ S⁻¹ = [[20, 2], [4, 10]] / 32;
    /// K ν = (18, −6) / 32 = (0.5625, −0.1875);
    /// K H P = [[44, 28], [28, 44]] / 32, so P⁺ = P − K H P = [[0.625, 0.125], [0.125, 0.625]].
    #[test]
    fn ekf_update_matches_a_correlated_hand_case() {
        let lm = Landmark {
            mean: Vector2::new(0.0, 0.0),
            cov: Matrix2::new(2.0, 1.0, 1.0, 2.0),
        };
        let h = Matrix2::new(1.0, 0.0, 0.0, 2.0);
        let r = Matrix2::new(1.0, 0.0, 0.0, 4.0);
        let out = ekf_update(&lm, &h, &Vector2::new(1.0, -1.0), &r).unwrap();
        assert!((out.mean - Vector2::new(0.5625, -0.1875)).norm() < 1e-12);
        // The exact posterior (P⁻¹ + HᵀR⁻¹H)⁻¹: P⁻¹ = [[2, −1], [−1, 2]]/3, HᵀR⁻¹H = diag(1, 1),
        // sum = [[5, −1], [−1, 5]]/3, inverse = 3/24·[[5, 1], [1, 5]] = [[0.625, 0.125], [0.125, 0.625]].
        assert!((out.cov - Matrix2::new(0.625, 0.125, 0.125, 0.625)).norm() < 1e-12);
    }

    #[test]
    fn initialisation_inverts_the_observation_and_maps_the_noise() {
        let pose = Vector3::new(0.0, 0.0, 0.0);
        let obs = Observation {
            range: 10.0,
            bearing: 0.0,
            id: 3,
        };
        let r = Matrix2::new(0.01, 0.0, 0.0, 0.0004);
        let lm = Landmark::initialise(&pose, &obs, &r).unwrap();
        assert!((lm.mean - Vector2::new(10.0, 0.0)).norm() < 1e-12);
        // Along the beam: σ_r²; across it: (r σ_b)² = 100 · 0.0004.
        assert!((lm.cov - Matrix2::new(0.01, 0.0, 0.0, 0.04)).norm() < 1e-12);
        let zero = Observation { range: 0.0, ..obs };
        assert!(Landmark::initialise(&pose, &zero, &r).is_none());
    }
}
