//! Per-particle landmark maps (FastSLAM, paper 001 §2.2.3 eq. 2.8) for the particle filter.
//!
//! # Why per particle
//!
//! With one shared map refined from the posterior mean, a landmark's error is the same for every
//! particle: the weights cannot tell a particle that is right from one that agrees with a wrong
//! map, and the map error feeds back into the pose through every particle at once (the filter
//! diverged by hundreds of metres on the evaluation flights). FastSLAM factorises the posterior
//! as `p(X₀:ₖ, m | Z, U) = p(m | X₀:ₖ, Z) p(X₀:ₖ | Z, U)`: given a particle's trajectory the
//! landmarks are independent, so each particle carries one small EKF per landmark, conditioned
//! on **its own** poses. A particle whose trajectory is wrong builds a map that disagrees with
//! its later observations, and loses weight.
//!
//! # A particle's landmark
//!
//! Anchored inverse depth, as the shared map ([`map`](crate::estimate::map)), but anchored at
//! the particle's own camera pose at the landmark's first observation: `x = (α, β, ρ)`, the
//! point `p_a + R_a (α, β, 1)ᵀ / ρ`, prior `ρ = 1 / initial_depth ± inverse_depth_sigma`,
//! `α, β` the first observation `± pixel_sigma`. The measurement from the particle's camera
//! `(R, p)` at an observation's time is `h = Rᵀ R_a (α, β, 1)ᵀ + ρ Rᵀ (p_a − p)` through the
//! pinhole: linear in `x` up to the projection, so the EKF is well conditioned at any depth —
//! why inverse depth and not a delayed triangulation: the landmark exists (and constrains the
//! rotation) from its second sight, and its depth converges as parallax accrues. The first sight
//! carries no information on the particle's pose (the landmark is placed from that pose) and is
//! not weighed.
//!
//! # Weight
//!
//! For every later observation the predictive density of the landmark EKF is the likelihood,
//! `ν ~ 𝒩(0, S)`, `S = H Σ Hᵀ + σ² I` (FastSLAM 1.0's weight), evaluated **before** the landmark
//! is updated with the observation. Two forms ([`SlamLikelihood`]):
//!
//! - `Gaussian` (default): the product over features of `(1 − ε) 𝒩(ν; 0, S) + ε / A` (an outlier
//!   mixture with the image area `A`, so that one wrong match cannot zero a particle), tempered
//!   by `1 / temperature`.
//! - `Kde`: paper 000 §3.4's mean of kernels over the features, with each kernel the anisotropic
//!   Gaussian `h_j² I + f² H Σ Hᵀ` (the §3.4 kernel marginalised over the particle's landmark —
//!   [`Kernel::widened`](super::kde::Kernel::widened) with the full projected covariance).
//!
//! The default is the product: the KDE's mean of kernels rewards a particle for fitting any one
//! feature well, which against a known map is robust but here lets a particle whose map slowly
//! drifts keep its weight; measured on the tuning flights (README, `vio_eval`).
//!
//! # Storage
//!
//! `N × capacity` landmarks in a [`CowSlots`] pool: resampling copies rows of chunk indices,
//! a write copies a chunk only if another particle shares it; no allocation after construction.
//! Landmarks are keyed by the shared map's slot and serial ([`LandmarkSlot`]): the shared map
//! associates tracks with landmarks (and re-identifies revisited ones, which closes loops per
//! particle); each particle keeps its own estimate of every slot.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

use super::ParticleFilter;
use super::cow::CowSlots;
use super::kde;
use crate::estimate::vio::MatchedObservation;
use crate::params::ParamError;

/// Chunk size of the per-particle store, landmarks.
pub const CHUNK: usize = 8;

/// Which likelihood weighs the particles in SLAM; see the [module docs](self).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SlamLikelihood {
    /// Product of per-feature predictive densities with an outlier floor.
    Gaussian,
    /// Paper 000 §3.4 mean of kernels, each widened by the landmark's projected covariance.
    #[default]
    Kde,
}

/// Parameters of the per-particle maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlamParams {
    /// Keep per-particle landmark estimates (FastSLAM). Default `true`; `false`: every particle
    /// uses the shared map's estimate (the earlier design).
    pub per_particle: bool,
    /// The weight's form. Default [`SlamLikelihood::Kde`].
    pub likelihood: SlamLikelihood,
    /// Landmark slots per particle (must cover the shared map's capacity). Default 1024.
    pub capacity: usize,
    /// Tracker noise for the landmark filters, pixels. Default 0.75.
    pub pixel_sigma: f64,
    /// Depth prior of a new landmark, m. Default 3.
    pub initial_depth: f64,
    /// Standard deviation of the inverse-depth prior, 1/m. Default 0.5.
    pub inverse_depth_sigma: f64,
    /// Innovation gate of a landmark update (χ², 2 dof). Default 13.8 (99.9 %).
    pub gate_chi2: f64,
    /// Outlier probability `ε` of the Gaussian form. Default 0.02.
    pub outlier_probability: f64,
    /// A landmark is weighed once its `σ_ρ / ρ` is below this. Default 1 (from its second sight
    /// on, unless the prior is still the only depth information).
    pub weigh_relative_sigma: f64,
    /// The Gaussian form's log-likelihood is divided by this. Default 1.
    pub temperature: f64,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            per_particle: true,
            likelihood: SlamLikelihood::Kde,
            capacity: 1024,
            pixel_sigma: 0.75,
            initial_depth: 3.0,
            inverse_depth_sigma: 0.5,
            gate_chi2: 13.8,
            outlier_probability: 0.02,
            weigh_relative_sigma: 1.0,
            temperature: 1.0,
        }
    }
}

impl SlamParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.capacity == 0 {
            return Err(ParamError::new("pf", "slam.capacity", 0, "> 0"));
        }
        for (name, v) in [
            ("slam.pixel_sigma", self.pixel_sigma),
            ("slam.initial_depth", self.initial_depth),
            ("slam.inverse_depth_sigma", self.inverse_depth_sigma),
            ("slam.gate_chi2", self.gate_chi2),
            ("slam.weigh_relative_sigma", self.weigh_relative_sigma),
            ("slam.temperature", self.temperature),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new("pf", name, v, "> 0"));
            }
        }
        if !(self.outlier_probability > 0.0 && self.outlier_probability < 1.0) {
            return Err(ParamError::new(
                "pf",
                "slam.outlier_probability",
                self.outlier_probability,
                "in (0, 1)",
            ));
        }
        Ok(())
    }
}

/// One particle's estimate of one landmark; see the [module docs](self).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleLandmark {
    /// Anchor camera orientation (camera → world).
    pub anchor_r: Matrix3<f64>,
    /// Anchor camera position, m.
    pub anchor_p: Vector3<f64>,
    /// `(α, β, ρ)`.
    pub x: Vector3<f64>,
    /// Covariance of `x`.
    pub cov: Matrix3<f64>,
    /// Serial of the shared-map landmark this estimates.
    pub serial: u32,
    /// Holds an estimate.
    pub valid: bool,
}

impl ParticleLandmark {
    /// An empty slot.
    pub const EMPTY: ParticleLandmark = ParticleLandmark {
        anchor_r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        anchor_p: Vector3::new(0.0, 0.0, 0.0),
        x: Vector3::new(0.0, 0.0, 1.0),
        cov: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        serial: 0,
        valid: false,
    };

    /// A landmark first seen at normalised `uv` by a camera at `(r_wc, p_wc)`.
    pub fn new(
        serial: u32,
        uv: (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        params: &SlamParams,
        focal: f64,
    ) -> Self {
        let sn = params.pixel_sigma / focal;
        let sr = params.inverse_depth_sigma;
        ParticleLandmark {
            anchor_r: *r_wc,
            anchor_p: *p_wc,
            x: Vector3::new(uv.0, uv.1, 1.0 / params.initial_depth),
            cov: Matrix3::from_diagonal(&Vector3::new(sn * sn, sn * sn, sr * sr)),
            serial,
            valid: true,
        }
    }

    /// The point in the world, m.
    pub fn world(&self) -> Vector3<f64> {
        self.anchor_p + self.anchor_r * Vector3::new(self.x.x, self.x.y, 1.0) / self.x.z
    }

    /// `σ_ρ / ρ`.
    pub fn relative_sigma(&self) -> f64 {
        libm::sqrt(self.cov[(2, 2)].max(0.0)) / self.x.z.abs().max(1e-12)
    }

    /// The prediction for a camera whose world → camera rotation is `r_cw` at `p_wc`: the
    /// predicted normalised coordinates, the 2 × 3 Jacobian in `x`, or `None` behind the camera.
    #[inline]
    pub fn predict(
        &self,
        r_cw: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let r_ca = r_cw * self.anchor_r;
        let t_ca = r_cw * (self.anchor_p - p_wc);
        let m = Vector3::new(self.x.x, self.x.y, 1.0);
        let h = r_ca * m + t_ca * self.x.z;
        if h.z < 1e-6 {
            return None;
        }
        let iz = 1.0 / h.z;
        let (u, v) = (h.x * iz, h.y * iz);
        let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz);
        let jx = Matrix3::from_columns(&[r_ca.column(0).into(), r_ca.column(1).into(), t_ca]);
        Some((Vector2::new(u, v), jp * jx))
    }

    /// The EKF update with innovation `nu`, Jacobian `hm`, innovation covariance inverse
    /// `s_inv` and measurement variance `r` (Joseph form).
    #[inline]
    pub fn correct(
        &mut self,
        nu: &Vector2<f64>,
        hm: &Matrix2x3<f64>,
        s_inv: &Matrix2<f64>,
        r: f64,
    ) {
        let k = self.cov * hm.transpose() * s_inv;
        self.x += k * nu;
        let i_kh = Matrix3::identity() - k * hm;
        self.cov = i_kh * self.cov * i_kh.transpose() + k * k.transpose() * r;
        if self.x.z < 1e-3 {
            self.x.z = 1e-3;
        }
    }
}

/// The per-particle maps of a [`ParticleFilter`].
#[derive(Clone, Debug)]
pub struct ParticleMaps {
    /// The landmarks.
    pub store: CowSlots<ParticleLandmark, CHUNK>,
    /// Observations weighed in all (particles × features).
    pub weighed: u64,
    /// Landmark updates rejected by the gate.
    pub gated: u64,
    /// Sum of the squared Mahalanobis innovations of the weighed observations (a consistent
    /// model averages 2 per observation).
    pub d2_sum: f64,
}

impl ParticleMaps {
    /// Maps for `particles` particles.
    pub fn new(particles: usize, params: &SlamParams) -> Self {
        ParticleMaps {
            store: CowSlots::new(particles, params.capacity, ParticleLandmark::EMPTY),
            weighed: 0,
            gated: 0,
            d2_sum: 0.0,
        }
    }
}

impl ParticleFilter {
    /// The per-particle maps, if the filter keeps them.
    pub fn particle_maps(&self) -> Option<&ParticleMaps> {
        self.maps.as_ref()
    }

    /// The measurement step with per-particle landmarks; see the [module docs](self).
    pub(super) fn weigh_slam(&mut self, obs: &[MatchedObservation], dt: f64) {
        let m = obs.len().min(self.params.max_observations);
        let obs = &obs[..m];
        let focal = self.camera.focal();
        let sp = self.params.slam;
        let sn2 = (sp.pixel_sigma / focal) * (sp.pixel_sigma / focal);
        let f2 = focal * focal;
        let kde_mode = sp.likelihood == SlamLikelihood::Kde;
        self.stats.updates += 1;
        self.stats.last_lambda = 1.0;
        self.stats.lambda_sum += 1.0;
        if kde_mode {
            for (pt, o) in self.points.iter_mut().zip(obs) {
                *pt = o.px;
            }
            kde::adaptive_kernels(&self.points[..m], &self.params.kde, &mut self.kernels[..m]);
        }
        // ln(ε / A), A the image area in px² (a uniform outlier density).
        let area = f64::from(self.camera.width) * f64::from(self.camera.height);
        let ln_out = libm::log(sp.outlier_probability / area);
        let ln_in = libm::log(1.0 - sp.outlier_probability);
        let ln_2pi = libm::log(core::f64::consts::TAU);
        let inv_temp = 1.0 / sp.temperature;
        let Some(maps) = self.maps.as_mut() else {
            return;
        };
        for i in 0..self.particles.len() {
            let (np, na) = {
                // `move_noise` borrows all of `self`; inline its pose part here.
                let s = libm::sqrt(dt.max(0.0));
                let p = &self.params;
                let (sv, sbg, sba) = (
                    p.sigma_velocity * s,
                    p.sigma_gyro_bias * s,
                    p.sigma_accel_bias * s,
                );
                let (spos, satt) = (p.sigma_position * s, p.sigma_attitude * s);
                let z: [f64; 15] = super::normals(&mut self.rng);
                let x = &mut self.particles[i];
                x.v += Vector3::new(z[0], z[1], z[2]) * sv;
                x.bg += Vector3::new(z[3], z[4], z[5]) * sbg;
                x.ba += Vector3::new(z[6], z[7], z[8]) * sba;
                (
                    Vector3::new(z[9], z[10], z[11]) * spos,
                    Vector3::new(z[12], z[13], z[14]) * satt,
                )
            };
            let x = &mut self.particles[i];
            x.p += np;
            x.q = super::perturb(&x.q, &na);
            let r_wb = x.q.to_rotation_matrix().into_inner();
            let r_bw = r_wb.transpose();
            let p_i = x.p;
            let mut ll = 0.0;
            let mut used = 0usize;
            for (j, o) in obs.iter().enumerate() {
                // The particle's camera at the observation's time.
                let r_cw = o.rel_r.tr_mul(&r_bw);
                let p_c = p_i + r_wb * o.rel_p;
                let Some(slot) = o.slot else {
                    // A known landmark: its given position and covariance.
                    let c = r_cw * (o.world - p_c);
                    if c.z <= 0.05 {
                        continue;
                    }
                    let iz = 1.0 / c.z;
                    let nu = Vector2::new(o.uv.0 - c.x * iz, o.uv.1 - c.y * iz);
                    let jw =
                        Matrix2x3::new(iz, 0.0, -c.x * iz * iz, 0.0, iz, -c.y * iz * iz) * r_cw;
                    let s = jw * o.world_cov * jw.transpose() + Matrix2::identity() * sn2;
                    if let Some(t) = log_density(&nu, &s, f2, ln_2pi) {
                        self.terms[used] = t;
                        used += 1;
                    }
                    continue;
                };
                let idx = slot.index as usize;
                if idx >= maps.store.slots() {
                    continue;
                }
                let lm = maps.store.get_mut(i, idx);
                if !lm.valid || lm.serial != slot.serial {
                    *lm = ParticleLandmark::new(
                        slot.serial,
                        o.uv,
                        &r_cw.transpose(),
                        &p_c,
                        &sp,
                        focal,
                    );
                    continue;
                }
                let Some((pred, hm)) = lm.predict(&r_cw, &p_c) else {
                    continue;
                };
                let nu = Vector2::new(o.uv.0 - pred.x, o.uv.1 - pred.y);
                let hph = hm * lm.cov * hm.transpose();
                let s = hph + Matrix2::identity() * sn2;
                let Some(s_inv) = s.try_inverse() else {
                    continue;
                };
                let d2 = (nu.transpose() * s_inv * nu)[0];
                let weigh = lm.relative_sigma() < sp.weigh_relative_sigma;
                if weigh {
                    let t = if kde_mode {
                        let h2 = 0.5 / self.kernels[j].inv2h2 / f2;
                        log_density(&nu, &(hph + Matrix2::identity() * h2), f2, ln_2pi)
                    } else {
                        // ln 𝒩 in pixels: −d²/2 − ln 2π − ½ ln det(f² S).
                        let det = s.determinant() * f2 * f2;
                        (det > 0.0).then(|| -0.5 * d2 - ln_2pi - 0.5 * libm::log(det))
                    };
                    if let Some(t) = t {
                        self.terms[used] = t;
                        used += 1;
                        maps.d2_sum += d2.min(100.0);
                    }
                }
                if d2 <= sp.gate_chi2 {
                    lm.correct(&nu, &hm, &s_inv, sn2);
                } else {
                    maps.gated += 1;
                }
            }
            maps.weighed += used as u64;
            if used > 0 {
                let terms = &self.terms[..used];
                if kde_mode {
                    let max = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let sum: f64 = terms.iter().map(|t| libm::exp(t - max)).sum();
                    ll = max + libm::log(sum) - libm::log(used as f64);
                } else {
                    for &t in terms {
                        // ln((1 − ε) 𝒩 + ε / A)
                        let a = ln_in + t;
                        let hi = a.max(ln_out);
                        ll += hi + libm::log(libm::exp(a - hi) + libm::exp(ln_out - hi));
                    }
                    ll *= inv_temp;
                }
            }
            self.log_w[i] += ll;
        }
        self.normalise();
        self.resample_if_needed();
        self.recompute_estimate();
    }
}

/// `ln 𝒩(ν; 0, S)` for a normalised-coordinate residual, expressed in pixels (`f² S`).
#[inline]
fn log_density(nu: &Vector2<f64>, s: &Matrix2<f64>, f2: f64, ln_2pi: f64) -> Option<f64> {
    let det = s.determinant();
    if !(det > 0.0) {
        return None;
    }
    let s_inv = s.try_inverse()?;
    let d2 = (nu.transpose() * s_inv * nu)[0];
    Some(-0.5 * d2 - ln_2pi - 0.5 * libm::log(det * f2 * f2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn look(p: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        (r, p)
    }

    #[test]
    fn a_particle_landmark_converges_to_its_point_with_parallax() {
        let params = SlamParams::default();
        let x = Vector3::new(0.5, 4.0, 1.2);
        let obs = |r: &Matrix3<f64>, p: &Vector3<f64>| {
            let c = r.transpose() * (x - p);
            (c.x / c.z, c.y / c.z)
        };
        let (r0, p0) = look(Vector3::new(0.0, 0.0, 1.0));
        let mut lm = ParticleLandmark::new(3, obs(&r0, &p0), &r0, &p0, &params, 200.0);
        let sn2 = (0.75f64 / 200.0).powi(2);
        for k in 1..40 {
            let (r, p) = look(Vector3::new(0.02 * k as f64, 0.0, 1.0));
            let (pred, hm) = lm.predict(&r.transpose(), &p).unwrap();
            let (u, v) = obs(&r, &p);
            let nu = Vector2::new(u - pred.x, v - pred.y);
            let s = hm * lm.cov * hm.transpose() + Matrix2::identity() * sn2;
            lm.correct(&nu, &hm, &s.try_inverse().unwrap(), sn2);
        }
        assert!((lm.world() - x).norm() < 1e-6, "{:?}", lm.world());
        assert!(lm.relative_sigma() < 0.05, "{}", lm.relative_sigma());
        // The prediction from a new viewpoint is the projection of the point.
        let (r, p) = look(Vector3::new(-0.5, 1.0, 1.3));
        let (pred, _) = lm.predict(&r.transpose(), &p).unwrap();
        let (u, v) = obs(&r, &p);
        assert!((pred.x - u).abs() < 1e-6 && (pred.y - v).abs() < 1e-6);
    }
}
