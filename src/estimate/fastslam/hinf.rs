//! The H∞ landmark update of paper 003 (§2.1 and §4.2), the replacement for the EKF update of
//! FastSLAM 2.0's landmark filters in "H∞ FastSLAM 2.0" and "PSO & H∞ FastSLAM 2.0".
//!
//! ## From the paper's equations to this update
//!
//! Paper 003 states the H∞ filter for a linear system (Eq. 1) `X_{k+1} = Φ_k X_k + W_k`,
//! `y_k = H_k X_k + V_k`, estimating `z_k = L_k X_k` (Eq. 2) so that the energy gain from the
//! disturbances `(W, V, X_0 − X̂_0)` to the estimation error stays below `γ` (Theorem 1). With
//! `θ = γ⁻²` and `S̄ = L_kᵀ S L_k` (the weighting of the estimated quantity), the filter exists
//! when (Eq. 3)
//!
//! ```text
//! P_k⁻¹ − θ·S̄ + H_kᵀ R_k⁻¹ H_k  > 0,
//! ```
//!
//! and Eqs. (4)–(5) are the Riccati recursion and the gain:
//!
//! ```text
//! K_k     = P_k [I − θ S̄ P_k + H_kᵀ R_k⁻¹ H_k P_k]⁻¹ H_kᵀ R_k⁻¹
//! X̂_{k+1} = Φ_k X̂_k + Φ_k K_k (y_k − H_k X̂_k)
//! P_{k+1} = Φ_k P_k [I − θ S̄ P_k + H_kᵀ R_k⁻¹ H_k P_k]⁻¹ Φ_kᵀ + Q_k.
//! ```
//!
//! §4.2 applies this to one landmark of one particle: the state is the landmark itself
//! (Eq. 24: `Φ = I`, `W = 0`, a static point; `L = I`, so `S̄ = S`, identity by default), the
//! measurement is the range–bearing model linearised at the landmark's estimate (Eqs. 22–23,
//! `H = G_θ`, the Jacobian of `g(s, θ)` with respect to the landmark, evaluated at the
//! particle's pose), and the prediction is `ẑ = g(s, μ̂)` (Eq. 25). With `Φ = I` and `Q = 0`,
//! `P [I − θ S̄ P + HᵀR⁻¹H P]⁻¹ = (P⁻¹ − θ S̄ + HᵀR⁻¹H)⁻¹`, so Eqs. (26)–(27) become
//!
//! ```text
//! J   = P⁻¹ − θ·S̄ + Hᵀ R⁻¹ H          (must be positive definite: Eq. 3; checked by Cholesky)
//! P⁺  = J⁻¹
//! K   = P⁺ Hᵀ R⁻¹
//! μ̂⁺  = μ̂ + K (z − g(s, μ̂))           (bearing difference wrapped)
//! ```
//!
//! At `θ = 0` (`γ → ∞`) this is the EKF update in information form, identical to
//! [`super::landmark::ekf_update`]; for `θ > 0` the posterior covariance is larger than the
//! EKF's (the filter guards against the worst disturbance rather than trusting the noise
//! model), which is what the paper credits for the better consistency.
//!
//! ## When `J` is not positive definite
//!
//! For a given `γ` the condition fails when the landmark's posterior information
//! `J₀ = P⁻¹ + HᵀR⁻¹H` has an eigenvalue `≤ θ` (for `S̄ = I`) — a landmark known to worse than
//! about `γ` metres, typically one far away. The paper does not say what to do then. This
//! implementation falls back to `θ = 0` (the EKF update) for that update and reports it
//! ([`HInfOutcome::Fallback`]); the filter counts these in
//! [`FastSlamStats::hinf_fallbacks`](super::FastSlamStats::hinf_fallbacks).
//!
//! The bare condition `J > 0` is not enough numerically: as `J` approaches singularity,
//! `P⁺ = J⁻¹` and the gain grow without bound (with `γ = 3 m` on the shared PythonRobotics
//! logs, whose filter noise is large, landmark estimates overflowed to NaN within 500 steps).
//! `J` is therefore accepted only with a margin, `J ≥ ρ·J₀` in the Loewner order — checked by
//! the Cholesky factorisation of `J − ρ·J₀ = (1 − ρ)·J₀ − θ·S̄` — so that one H∞ update at most
//! multiplies the EKF posterior covariance by `1/ρ` in any direction. `ρ` is
//! [`HInfParams::margin`] (default 0.1); `ρ = 0` is the bare condition of Eq. (3).

use nalgebra::{Matrix2, Vector2};

use super::landmark::Landmark;
use super::linalg::{inv2_spd, is_pd2, sym2};

/// Parameters of the H∞ landmark filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HInfParams {
    /// The attenuation level `γ` (> 0), in metres for the default identity weighting;
    /// `θ = γ⁻²`. Paper 003 gives no value. Default 5 m: above about 2 m no update falls back
    /// in paper 003's setting (σ_θ = 4°, 30 m range), and above about 5 m none does on the
    /// shared PythonRobotics logs (σ_θ = 10° assumed by the filter); the README gives the sweep.
    pub gamma: f64,
    /// `S̄ = LᵀSL`, the weighting of the estimation error (symmetric positive semi-definite).
    /// Identity: every direction of the landmark's position error counts alike.
    pub weighting: Matrix2<f64>,
    /// `ρ` in `[0, 1)`: `J` must satisfy `J ≥ ρ·J₀` (see the [module docs](self)).
    pub margin: f64,
}

impl Default for HInfParams {
    fn default() -> Self {
        HInfParams {
            gamma: 5.0,
            weighting: Matrix2::identity(),
            margin: 0.1,
        }
    }
}

impl HInfParams {
    /// `θ = γ⁻²`.
    #[inline]
    pub fn theta(&self) -> f64 {
        1.0 / (self.gamma * self.gamma)
    }
}

/// How an H∞ update went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HInfOutcome {
    /// `J` was positive definite: the H∞ update was applied.
    Robust,
    /// `J` was not positive definite for this `θ`: the `θ = 0` (EKF) update was applied.
    Fallback,
}

/// The H∞ update of one landmark (see the [module docs](self)): `h` is `G_θ` at the current
/// estimate, `innovation` is `z − g(s, μ̂)`, `obs_cov` is `R`, `theta` is `γ⁻²`, `s_bar` the
/// weighting, `margin` is `ρ`. `None` if `P` or `R` is not positive definite or the result is
/// not finite (the estimate is unusable; the caller keeps the old one).
pub fn hinf_update(
    lm: &Landmark,
    h: &Matrix2<f64>,
    innovation: &Vector2<f64>,
    obs_cov: &Matrix2<f64>,
    theta: f64,
    s_bar: &Matrix2<f64>,
    margin: f64,
) -> Option<(Landmark, HInfOutcome)> {
    hinf_update_rinv(lm, h, innovation, &inv2_spd(obs_cov)?, theta, s_bar, margin)
}

/// [`hinf_update`] with `R⁻¹` given (the filter inverts `R` once, not per update).
#[inline]
pub(crate) fn hinf_update_rinv(
    lm: &Landmark,
    h: &Matrix2<f64>,
    innovation: &Vector2<f64>,
    r_inv: &Matrix2<f64>,
    theta: f64,
    s_bar: &Matrix2<f64>,
    margin: f64,
) -> Option<(Landmark, HInfOutcome)> {
    let p_inv = inv2_spd(&lm.cov)?;
    let ht_rinv = h.transpose() * r_inv;
    let info = sym2(&(p_inv + ht_rinv * h));
    let robust = sym2(&(info - s_bar * theta));
    let (j, outcome) = if theta <= 0.0 {
        (info, HInfOutcome::Robust)
    } else if is_pd2(&(robust - info * margin)) {
        (robust, HInfOutcome::Robust)
    } else {
        (info, HInfOutcome::Fallback)
    };
    let cov = inv2_spd(&j)?;
    let k = cov * ht_rinv;
    let mean = lm.mean + k * innovation;
    if !(mean.iter().all(|v| v.is_finite()) && cov.iter().all(|v| v.is_finite())) {
        return None;
    }
    Some((Landmark { mean, cov }, outcome))
}

#[cfg(test)]
mod tests {
    use super::super::landmark::ekf_update;
    use super::*;

    fn case() -> (Landmark, Matrix2<f64>, Vector2<f64>, Matrix2<f64>) {
        (
            Landmark {
                mean: Vector2::new(3.0, 4.0),
                cov: Matrix2::new(0.5, 0.1, 0.1, 0.3),
            },
            Matrix2::new(0.6, 0.8, -0.032, 0.024),
            Vector2::new(0.2, -0.03),
            Matrix2::new(0.0064, 0.0, 0.0, 0.0049),
        )
    }

    #[test]
    fn theta_to_zero_is_the_ekf_update() {
        let (lm, h, v, r) = case();
        let ekf = ekf_update(&lm, &h, &v, &r).unwrap();
        let (zero, outcome) = hinf_update(&lm, &h, &v, &r, 0.0, &Matrix2::identity(), 0.1).unwrap();
        assert_eq!(outcome, HInfOutcome::Robust);
        assert!((zero.mean - ekf.mean).norm() < 1e-12, "{zero:?} {ekf:?}");
        assert!((zero.cov - ekf.cov).norm() < 1e-12);
        let (tiny, _) = hinf_update(&lm, &h, &v, &r, 1e-9, &Matrix2::identity(), 0.1).unwrap();
        assert!((tiny.mean - ekf.mean).norm() < 1e-9);
        assert!((tiny.cov - ekf.cov).norm() < 1e-9);
    }

    #[test]
    fn robust_update_is_more_cautious_than_the_ekf() {
        let (lm, h, v, r) = case();
        let ekf = ekf_update(&lm, &h, &v, &r).unwrap();
        let (hinf, outcome) = hinf_update(&lm, &h, &v, &r, 1.0, &Matrix2::identity(), 0.1).unwrap();
        assert_eq!(outcome, HInfOutcome::Robust);
        // P_H∞ − P_EKF is positive semi-definite.
        let d = hinf.cov - ekf.cov;
        assert!(d[(0, 0)] >= 0.0 && d.determinant() >= -1e-15, "{d}");
        // And by construction J = P⁻¹ − θI + HᵀR⁻¹H.
        let j = lm.cov.try_inverse().unwrap() - Matrix2::identity()
            + h.transpose() * r.try_inverse().unwrap() * h;
        assert!((hinf.cov * j - Matrix2::identity()).norm() < 1e-9);
    }

    #[test]
    fn indefinite_j_falls_back_to_the_ekf_and_says_so() {
        let (lm, h, v, r) = case();
        let ekf = ekf_update(&lm, &h, &v, &r).unwrap();
        // θ far above the posterior information makes J indefinite.
        let (out, outcome) = hinf_update(&lm, &h, &v, &r, 1e9, &Matrix2::identity(), 0.1).unwrap();
        assert_eq!(outcome, HInfOutcome::Fallback);
        assert!((out.mean - ekf.mean).norm() < 1e-12);
        assert!((out.cov - ekf.cov).norm() < 1e-12);
    }
}
