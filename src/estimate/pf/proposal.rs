//! The hybrid proposal of paper 000 §3.3:
//!
//! ```text
//! π(x_k | x_{k−1}, u_k, z_k) = λ 𝒩(x̂_IMU, Σ_move) + (1 − λ) 𝒩(x̂_feat, Σ_feat)
//! ```
//!
//! - `x̂_IMU` is each particle's deterministic IMU propagation (done by the filter).
//! - `x̂_feat` is the pose that explains the matched feature positions best — the "matched
//!   feature-shift calculation" of the paper against the map — found here by [`feature_pose`]:
//!   Gauss–Newton on the pixel reprojection errors of the matched landmarks (Huber-weighted),
//!   started from the mean IMU prediction, over position (world) and a right-multiplied rotation
//!   error (body), a few iterations. `Σ_feat` is its Gauss–Newton covariance
//!   `s² (JᵀWJ)⁻¹` with `s² = max(σ², robust residual variance)`, inflated by `inflation²`.
//!   The mixture acts on the pose (6-D); velocity and biases always come from the particle's own
//!   IMU propagation plus their part of `Σ_move`.
//! - **Two forms of the feature term** ([`FeatureTerm`]). *Global* (default) is the paper's
//!   literal `𝒩(x̂_feat, Σ_feat)`, the same for every particle, with the paper's weight update
//!   `w ∝ w_prev · L(z | x)`. *Fused* is the importance-sampling-correct alternative: the
//!   feature pose fused with each particle's own prediction,
//!   `𝒩(x̂_IMU,i ⊕ K_f (x̂_feat ⊖ x̂_IMU,i), Σ_fused)`, `Σ_fused = (Σ_move⁻¹ + Σ_feat⁻¹)⁻¹`,
//!   `K_f = Σ_fused Σ_feat⁻¹` (the Gaussian "optimal" proposal of FastSLAM 2.0 with the feature
//!   pose as the measurement), with the mixture's importance correction below. The global form
//!   with that correction degenerates (a global sample almost never lies where its parent's
//!   transition density is appreciable: measured N_eff ≈ 1.5 of 64 and divergence), hence the
//!   fused form. On the tuning flights against a known map the global form tracked every
//!   flight (≈ 1.4 cm) while the fused one, limited by what 64 particles can explore through
//!   `Σ_move`, lost some; so global is the default. The global form is biased towards the
//!   feature pose: it makes the filter follow the map, which is what a localiser should do and
//!   what lets a SLAM map drift with it (README).
//! - **λ, the exact rule.** The paper makes λ "adaptive, increasing when the innovation
//!   covariance grows beyond a threshold, indicating larger process noise or bias". We measure
//!   the innovation as the normalised distance between the feature pose and the mean IMU
//!   prediction, `d² = δᵀ (Σ_pred + Σ_feat)⁻¹ δ`, `δ = x̂_feat ⊖ x̄_IMU` (6-D), with `Σ_pred` the
//!   particles' pose covariance after prediction, and set
//!   `λ = λ_max` for `d² ≤ τ` (τ = χ²₆(0.95) = 12.59) and `λ = max(λ_min, λ_max τ / d²)` beyond.
//!   A large innovation means the IMU prediction has drifted (process noise or bias larger than
//!   modelled), so the rule moves proposal mass to the feature term: in the paper's equation λ
//!   weights the IMU term, and "more weight on the IMU when the IMU is contradicted" would defeat
//!   the stated purpose, so we read the sentence as adapting the mixture towards the data when
//!   the innovation grows. Without a feature pose (fewer than `min_observations` matches, or a
//!   singular system) λ = 1.
//!
//! With the fused term the particle weights carry the importance correction of the mixture: a
//! particle drawn from
//! π gets `w ∝ w_prev · L(z | x) · p(x | x_prev) / π(x | x_prev, z)` with the transition
//! `p(x | x_prev) = 𝒩(x̂_IMU, Σ_move)`, i.e. a factor `1 / (λ + (1 − λ) 𝒩_fused(x) / 𝒩_IMU(x))`
//! on the pose. The paper's `w ∝ w_prev · L` (used with the global term) omits it.

use nalgebra::{Cholesky, Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, Vector3, Vector6};

use crate::estimate::vio::MatchedObservation;
use crate::params::ParamError;

/// χ²₆ at 95 %: the innovation threshold τ of the λ rule.
pub const CHI2_6_95: f64 = 12.591_587;

/// Parameters of the hybrid proposal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProposalParams {
    /// λ while the innovation is within τ. Default 0.75.
    pub lambda_max: f64,
    /// Smallest λ. Default 0.25.
    pub lambda_min: f64,
    /// Innovation threshold τ on `d²`. Default [`CHI2_6_95`].
    pub threshold: f64,
    /// Gauss–Newton iterations of the feature pose. Default 3.
    pub iterations: u32,
    /// Huber threshold of the feature pose, pixels. Default 2.
    pub huber_px: f64,
    /// Floor of the residual standard deviation in `Σ_feat`, pixels. Default 1.
    pub sigma_px: f64,
    /// Factor on the standard deviations of `Σ_feat`. Default 1.5.
    pub inflation: f64,
    /// Fewest matches for a feature pose. Default 6.
    pub min_observations: usize,
    /// The form of the feature term: the paper's literal [`FeatureTerm::Global`] (default,
    /// chosen on the tuning flights) or [`FeatureTerm::Fused`].
    pub feature_term: FeatureTerm,
}

/// The form of the feature term of the proposal; see the [module docs](self).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FeatureTerm {
    /// `𝒩(x̂_IMU,i ⊕ K_f (x̂_feat ⊖ x̂_IMU,i), Σ_fused)`, importance-corrected.
    Fused,
    /// The paper's `𝒩(x̂_feat, Σ_feat)` for every particle, weighted as the paper writes it
    /// (`w ∝ w_prev · L`, no importance correction): robust recovery from IMU drift at the
    /// price of a bias towards the feature pose.
    #[default]
    Global,
}

impl Default for ProposalParams {
    fn default() -> Self {
        ProposalParams {
            lambda_max: 0.75,
            lambda_min: 0.25,
            threshold: CHI2_6_95,
            iterations: 3,
            huber_px: 2.0,
            sigma_px: 1.0,
            inflation: 1.5,
            min_observations: 6,
            feature_term: FeatureTerm::Global,
        }
    }
}

impl ProposalParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(0.0..=1.0).contains(&self.lambda_min)
            || !(self.lambda_min..=1.0).contains(&self.lambda_max)
        {
            return Err(ParamError::new(
                "pf",
                "lambda_max",
                self.lambda_max,
                "0 ≤ lambda_min ≤ lambda_max ≤ 1",
            ));
        }
        for (name, v) in [
            ("threshold", self.threshold),
            ("huber_px", self.huber_px),
            ("sigma_px", self.sigma_px),
            ("inflation", self.inflation),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new("pf", name, v, "> 0"));
            }
        }
        if self.min_observations < 3 {
            return Err(ParamError::new(
                "pf",
                "min_observations",
                self.min_observations,
                "≥ 3",
            ));
        }
        Ok(())
    }

    /// λ for the normalised innovation `d2` (the rule in the [module docs](self)).
    pub fn lambda(&self, d2: f64) -> f64 {
        if d2.is_nan() || d2 <= self.threshold {
            // Also NaN: no evidence of drift.
            self.lambda_max
        } else {
            (self.lambda_max * self.threshold / d2).max(self.lambda_min)
        }
    }
}

/// The feature-driven pose `x̂_feat` and its covariance `Σ_feat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeaturePose {
    /// Rotation camera → world.
    pub r: Matrix3<f64>,
    /// Camera position, world, m.
    pub p: Vector3<f64>,
    /// Covariance of `(δp, δθ)`.
    pub cov: Matrix6<f64>,
    /// Lower Cholesky factor of `cov`.
    pub chol: Matrix6<f64>,
    /// RMS reprojection error at the solution, pixels.
    pub rms_px: f64,
}

/// Camera point of `o` and its Jacobian (pixels) with respect to `(δp, δθ)` of the update-time
/// pose `(r_t = Rᵀ, p)`; `None` behind the camera.
#[inline]
pub(crate) fn project_with_jacobian(
    o: &MatchedObservation,
    r_t: &Matrix3<f64>,
    p: &Vector3<f64>,
    focal: f64,
) -> Option<((f64, f64), SMatrix<f64, 2, 6>)> {
    let y = r_t * (o.world - p);
    let xc = o.rel_r.tr_mul(&(y - o.rel_p));
    if xc.z < 0.05 {
        return None;
    }
    let iz = 1.0 / xc.z;
    let (u, v) = (xc.x * iz, xc.y * iz);
    let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal;
    // ∂(u, v)/∂y through ΔRᵀ first (2 × 3), then its two factors: −R_t for the position and
    // [y]× for the rotation error — the same products as `jp (ΔRᵀ R_t)`, `jp (ΔRᵀ [y]×)`
    // associated the cheaper way.
    let a = jp * o.rel_r.transpose();
    let mut j = SMatrix::<f64, 2, 6>::zeros();
    j.fixed_view_mut::<2, 3>(0, 0).copy_from(&-(a * r_t));
    j.fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&(a * y.cross_matrix()));
    Some(((u, v), j))
}

/// Gauss–Newton feature pose from the start pose `(r0, p0)`; see the [module docs](self).
pub fn feature_pose(
    obs: &[MatchedObservation],
    r0: &Matrix3<f64>,
    p0: &Vector3<f64>,
    focal: f64,
    params: &ProposalParams,
) -> Option<FeaturePose> {
    if obs.len() < params.min_observations {
        return None;
    }
    let mut r = *r0;
    let mut p = *p0;
    let mut h = Matrix6::zeros();
    let mut weighted_sq = 0.0;
    let mut used = 0usize;
    for it in 0..=params.iterations {
        // The upper triangle of `JᵀWJ`, row by row (21 entries): half the products of the
        // full 6 × 6, mirrored after the pass.
        let mut upper = [0.0f64; 21];
        let mut b = Vector6::zeros();
        weighted_sq = 0.0;
        used = 0;
        let r_t = r.transpose();
        for o in obs {
            let Some(((u, v), j)) = project_with_jacobian(o, &r_t, &p, focal) else {
                continue;
            };
            let res = nalgebra::Vector2::new(o.uv.0 - u, o.uv.1 - v) * focal;
            let n = res.norm();
            let w = if n <= params.huber_px {
                1.0
            } else {
                params.huber_px / n
            };
            let mut k = 0;
            for r in 0..6 {
                let (w0, w1) = (j[(0, r)] * w, j[(1, r)] * w);
                for c in r..6 {
                    upper[k] += w0 * j[(0, c)] + w1 * j[(1, c)];
                    k += 1;
                }
                b[r] += w0 * res.x + w1 * res.y;
            }
            weighted_sq += w * n * n;
            used += 1;
        }
        let mut k = 0;
        for r in 0..6 {
            for c in r..6 {
                h[(r, c)] = upper[k];
                h[(c, r)] = upper[k];
                k += 1;
            }
        }
        if used < params.min_observations {
            return None;
        }
        if it == params.iterations {
            break;
        }
        let delta = Cholesky::new(h)?.solve(&b);
        if !delta.iter().all(|d| d.is_finite()) {
            return None;
        }
        p += Vector3::new(delta[0], delta[1], delta[2]);
        r *= Rotation3::new(Vector3::new(delta[3], delta[4], delta[5])).into_inner();
    }
    let dof = (2 * used).saturating_sub(6).max(1) as f64;
    let s2 = (weighted_sq / dof).max(params.sigma_px * params.sigma_px);
    let cov = Cholesky::new(h)?.inverse() * (s2 * params.inflation * params.inflation);
    let chol = Cholesky::new(cov)?.l();
    Some(FeaturePose {
        r,
        p,
        cov,
        chol,
        rms_px: libm::sqrt(weighted_sq / used as f64),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    fn scene(
        r: &Matrix3<f64>,
        p: &Vector3<f64>,
        rng: &mut SeededRng,
    ) -> alloc::vec::Vec<MatchedObservation> {
        (0..30)
            .map(|_| {
                let pc = Vector3::new(
                    rng.unit() * 4.0 - 2.0,
                    rng.unit() * 3.0 - 1.5,
                    2.0 + rng.unit() * 4.0,
                );
                let world = r * pc + p;
                let noise = 0.5 / 200.0;
                MatchedObservation {
                    uv: (
                        pc.x / pc.z + rng.normal() * noise,
                        pc.y / pc.z + rng.normal() * noise,
                    ),
                    px: (0.0, 0.0),
                    world,
                    world_cov: Matrix3::zeros(),
                    rel_r: Matrix3::identity(),
                    rel_p: Vector3::zeros(),
                    slot: None,
                    mature: true,
                }
            })
            .collect()
    }

    #[test]
    fn gauss_newton_recovers_the_pose_and_a_consistent_covariance() {
        let mut rng = SeededRng::new(5);
        let r = Rotation3::from_euler_angles(0.1, -0.2, 0.7).into_inner();
        let p = Vector3::new(1.0, 2.0, 1.5);
        let obs = scene(&r, &p, &mut rng);
        let r0 = r * Rotation3::new(Vector3::new(0.02, -0.01, 0.015)).into_inner();
        let p0 = p + Vector3::new(0.05, -0.04, 0.03);
        let fp = feature_pose(&obs, &r0, &p0, 200.0, &ProposalParams::default()).unwrap();
        let err_p = (fp.p - p).norm();
        let err_r = Rotation3::from_matrix_unchecked(fp.r.transpose() * r).angle();
        assert!(err_p < 0.03 && err_r < 0.01, "{err_p} {err_r}");
        assert!(fp.rms_px < 1.0, "{}", fp.rms_px);
        let sd_p = libm::sqrt(fp.cov.fixed_view::<3, 3>(0, 0).trace());
        assert!(err_p < 5.0 * sd_p, "error {err_p} vs σ {sd_p}");
        assert!(feature_pose(&obs[..4], &r0, &p0, 200.0, &ProposalParams::default()).is_none());
    }

    #[test]
    fn lambda_follows_the_rule() {
        let p = ProposalParams::default();
        assert_eq!(p.lambda(1.0), 0.75);
        assert_eq!(p.lambda(f64::NAN), 0.75);
        assert!((p.lambda(2.0 * CHI2_6_95) - 0.375).abs() < 1e-12);
        assert_eq!(p.lambda(1e9), 0.25);
        assert!(
            ProposalParams {
                lambda_min: 0.9,
                ..ProposalParams::default()
            }
            .validate()
            .is_err()
        );
    }
}
