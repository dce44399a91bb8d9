//! The kernel-density likelihood of paper 000 §3.4:
//!
//! ```text
//! L(z_k | x_k⁽ⁱ⁾) = (1/M) Σ_j K_h_j(r_j⁽ⁱ⁾),   K_h(r) = exp(−r² / 2h²) / (2π h²)
//! ```
//!
//! over the reprojection residuals `r_j⁽ⁱ⁾ = ‖e_j − 𝒯(x_k⁽ⁱ⁾)‖` (pixels) of the `M` matched
//! features, with a 2-D Gaussian kernel. The paper writes `K(r/h)` without the `1/h²`; with
//! one bandwidth for all features that is a constant factor, but with per-feature bandwidths the
//! normalisation is what makes the sum a density, so it is kept.
//!
//! A mean of kernels (not a product of Gaussians) is what makes the weight robust: one wrong
//! match lowers a particle's likelihood by at most `1/M` of its value instead of sending it to
//! zero.
//!
//! **Adaptive bandwidth** ("h adaptive to the local event density"): Abramson's square-root law
//! for adaptive kernel estimates, with the local density of features in the image as the pilot:
//! `ρ_j = (1 + #{k ≠ j : ‖e_k − e_j‖ < R}) / πR²`, `g` their geometric mean, and
//! `h_j = h₀ √(g / ρ_j)`, clamped to `[h_min, h_max]`. Features in crowded regions (where a
//! tracker is more likely to jump to a neighbour, and where neighbouring residuals are
//! correlated) get narrower kernels; isolated ones wider kernels. Cost O(M²) once per update,
//! not per particle.
//!
//! **Landmark uncertainty** (an addition to the paper, on by default): each kernel is widened by
//! the landmark's own position covariance across the line of sight, projected to pixels at the
//! mean pose, `h_j² ← h_j² + f² σ²_⊥,j / z_j²` ([`Kernel::widened`]), i.e. the residual's
//! likelihood with the landmark marginalised. Against a known map this changes nothing (σ of a
//! few mm); on a map built from tracks it is what keeps the weights from trusting immature
//! geometry. Switch it off with [`KdeParams::landmark_uncertainty`] for the paper's literal form.

use crate::params::ParamError;

/// Parameters of the KDE likelihood.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdeParams {
    /// Base bandwidth `h₀`, pixels. Default 0.75 (chosen on the tuning flights: 1.5× the
    /// simulated tracker's 0.5 px noise; with 0.5, 1.0 or 1.5 the 64-particle filter lost the
    /// pose on some tuning flights even against a known map).
    pub bandwidth_px: f64,
    /// Radius of the pilot density, pixels. Default 24 (a tenth of the DVS width).
    pub density_radius_px: f64,
    /// Smallest bandwidth, pixels. Default 0.4.
    pub min_bandwidth_px: f64,
    /// Largest bandwidth, pixels. Default 3.
    pub max_bandwidth_px: f64,
    /// Widen each kernel by the landmark's own projected uncertainty,
    /// `h_j² ← h_j² + f² σ²_⊥,j / z_j²` ([`Kernel::widened`]). Default `true`.
    pub landmark_uncertainty: bool,
}

impl Default for KdeParams {
    fn default() -> Self {
        KdeParams {
            bandwidth_px: 0.75,
            density_radius_px: 24.0,
            min_bandwidth_px: 0.4,
            max_bandwidth_px: 3.0,
            landmark_uncertainty: true,
        }
    }
}

impl KdeParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("bandwidth_px", self.bandwidth_px),
            ("density_radius_px", self.density_radius_px),
            ("min_bandwidth_px", self.min_bandwidth_px),
            ("max_bandwidth_px", self.max_bandwidth_px),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new("pf", name, v, "> 0"));
            }
        }
        if self.min_bandwidth_px > self.max_bandwidth_px {
            return Err(ParamError::new(
                "pf",
                "min_bandwidth_px",
                self.min_bandwidth_px,
                "≤ max_bandwidth_px",
            ));
        }
        Ok(())
    }
}

/// Per-feature kernel constants: `inv2h2 = 1 / 2h²` and `log_norm = −ln(2π h²)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Kernel {
    /// `1 / (2 h²)`, 1/px².
    pub inv2h2: f64,
    /// `−ln(2π h²)`.
    pub log_norm: f64,
}

impl Kernel {
    /// The kernel of bandwidth `h` pixels.
    pub fn new(h: f64) -> Self {
        Kernel {
            inv2h2: 0.5 / (h * h),
            log_norm: -libm::log(core::f64::consts::TAU * h * h),
        }
    }

    /// This kernel convolved with an isotropic Gaussian of variance `var_px2` (px²): the
    /// likelihood of a residual when the landmark itself is uncertain. The paper's kernel treats
    /// the map as exact, which it is in localisation; a landmark built from tracks carries the
    /// error of its depth and of the poses that placed it, several pixels at maturity
    /// (3 % of a 4 m depth is 12 cm, 6 px at f = 200 px), and a kernel of 0.75 px then
    /// prefers whichever particle happens to agree with a wrong landmark. Marginalising the
    /// landmark (`h² + σ²`, exact for Gaussians) gives those features the weight their
    /// uncertainty deserves — the same `R_j = σ² I + J Σ_w Jᵀ` the EKF uses.
    pub fn widened(&self, var_px2: f64) -> Self {
        let h2 = 0.5 / self.inv2h2 + var_px2.max(0.0);
        Kernel::new(libm::sqrt(h2))
    }
}

/// Writes the Abramson bandwidths of the features at pixel positions `points` into `out`
/// (same length). See the [module docs](self).
pub fn adaptive_kernels(points: &[(f64, f64)], params: &KdeParams, out: &mut [Kernel]) {
    let m = points.len();
    if m == 0 {
        return;
    }
    let r2 = params.density_radius_px * params.density_radius_px;
    // Neighbour counts first (stored as f64 in the output's inv2h2 slot).
    let mut log_sum = 0.0;
    for (j, a) in points.iter().enumerate() {
        let mut count = 1.0;
        for (k, b) in points.iter().enumerate() {
            let (dx, dy) = (a.0 - b.0, a.1 - b.1);
            if k != j && dx * dx + dy * dy < r2 {
                count += 1.0;
            }
        }
        out[j].inv2h2 = count;
        log_sum += libm::log(count);
    }
    // g / ρ_j = geometric-mean count / count (the πR² cancels).
    let log_g = log_sum / m as f64;
    for k in out.iter_mut().take(m) {
        let h = (params.bandwidth_px * libm::exp(0.5 * (log_g - libm::log(k.inv2h2))))
            .clamp(params.min_bandwidth_px, params.max_bandwidth_px);
        *k = Kernel::new(h);
    }
}

/// `ln L = ln((1/M) Σ_j K_h_j(r_j))` from squared residuals (px²), by log-sum-exp (no underflow
/// however far the particle is). `terms` is scratch of the same length. `−∞` for `M = 0`.
#[inline]
pub fn log_likelihood(sq_residuals: &[f64], kernels: &[Kernel], terms: &mut [f64]) -> f64 {
    let m = sq_residuals.len();
    if m == 0 {
        return f64::NEG_INFINITY;
    }
    for ((t, &r2), k) in terms.iter_mut().zip(sq_residuals).zip(kernels) {
        *t = k.log_norm - r2 * k.inv2h2;
    }
    super::log_sum_exp::log_mean_exp(&mut terms[..m])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_likelihood_is_the_mean_of_normalised_kernels() {
        let ks = [Kernel::new(1.0), Kernel::new(2.0)];
        let r2 = [1.0, 9.0];
        let mut t = [0.0; 2];
        let direct = 0.5
            * (libm::exp(-0.5) / core::f64::consts::TAU
                + libm::exp(-9.0 / 8.0) / (core::f64::consts::TAU * 4.0));
        assert!((log_likelihood(&r2, &ks, &mut t) - libm::log(direct)).abs() < 1e-12);
        // Far-off residuals do not underflow to −∞.
        let far = log_likelihood(&[1e6, 1e6], &ks, &mut t);
        assert!(far.is_finite() && far < -1e4);
        assert_eq!(log_likelihood(&[], &ks, &mut t), f64::NEG_INFINITY);
    }

    #[test]
    fn one_outlier_costs_at_most_its_share() {
        let ks = [Kernel::new(0.75); 10];
        let mut t = [0.0; 10];
        let clean = log_likelihood(&[0.25; 10], &ks, &mut t);
        let mut one_bad = [0.25; 10];
        one_bad[3] = 1e4;
        let bad = log_likelihood(&one_bad, &ks, &mut t);
        assert!(clean - bad < libm::log(10.0 / 9.0) + 1e-9);
    }

    #[test]
    fn widening_is_the_convolution_with_the_landmark_uncertainty() {
        let k = Kernel::new(1.0);
        assert_eq!(k.widened(0.0), k);
        assert_eq!(k.widened(-1.0), k);
        // 𝒩(0, 1) ∗ 𝒩(0, 3) = 𝒩(0, 4): bandwidth 2, and the normaliser follows.
        let w = k.widened(3.0);
        let two = Kernel::new(2.0);
        assert!((w.inv2h2 - two.inv2h2).abs() < 1e-15);
        assert!((w.log_norm - two.log_norm).abs() < 1e-12);
    }

    #[test]
    fn crowded_features_get_narrower_kernels() {
        let params = KdeParams::default();
        let pts = [
            (10.0, 10.0),
            (12.0, 10.0),
            (10.0, 13.0),
            (11.0, 11.0),
            (200.0, 150.0),
        ];
        let mut k = [Kernel::default(); 5];
        adaptive_kernels(&pts, &params, &mut k);
        let h = |k: &Kernel| libm::sqrt(0.5 / k.inv2h2);
        assert!(h(&k[0]) < h(&k[4]), "{} {}", h(&k[0]), h(&k[4]));
        assert!(k.iter().all(|k| {
            let h = h(k);
            h >= params.min_bandwidth_px - 1e-12 && h <= params.max_bandwidth_px + 1e-12
        }));
        // Uniform density: every bandwidth is h₀.
        let spread = [(0.0, 0.0), (100.0, 0.0), (0.0, 100.0)];
        let mut k = [Kernel::default(); 3];
        adaptive_kernels(&spread, &params, &mut k);
        assert!(k.iter().all(|k| (h(k) - params.bandwidth_px).abs() < 1e-12));
    }
}
