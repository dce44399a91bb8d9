//! Particle-filter visual-inertial pose estimation, paper 000 §3 (background: paper 001
//! §2.2.3).
//!
//! [`ParticleFilter`] keeps `N` particles of the full [`NavState`] (position, velocity,
//! orientation, gyro and accelerometer biases) with log-weights, and per measurement step:
//!
//! 1. **Prediction** (§3.2 eq. 1): each particle is propagated by IMU dead reckoning
//!    ([`NavState::propagate`], driven by the front end at every IMU sample), then perturbed by
//!    `η ~ 𝒩(0, Σ_move)` once per step, `Σ_move = diag(σ²) · dt` from the `sigma_*` densities.
//! 2. **Hybrid proposal** (§3.3, [`proposal`]): with probability λ a particle keeps the IMU
//!    sample, otherwise its pose is drawn from the feature-driven term (the paper's
//!    `𝒩(x̂_feat, Σ_feat)` by default, or a per-particle fused form with importance
//!    correction); λ adapts to the innovation by the rule stated in [`proposal`].
//! 3. **Weight** (§3.2 eq. 2, §3.4, [`kde`]): `ln w += ln L`, the kernel-density likelihood over
//!    the pixel reprojection residuals of the matched landmarks, bandwidth adaptive to the local
//!    feature density. Each observation is predicted from the particle's pose at the
//!    observation's own time (see [`vio`](super::vio)).
//! 4. **Resampling** (§3.2 eq. 3, [`resample`]) when `N_eff = 1/Σw² < N_thr`: systematic by
//!    default; stratified, residual and multinomial on request.
//!
//! In SLAM (no known map) the filter keeps **per-particle landmark maps** ([`slam`], FastSLAM,
//! paper 001 §2.2.3) instead of using the shared map's estimates, in a copy-on-write pool
//! ([`cow`]); steps 2–3 are then [`slam`]'s: by default the pose step is that of a shared
//! multi-state constraint filter (cloned poses in the shared vehicle covariance,
//! Rao-Blackwellised; `SlamParams::msckf`), else FastSLAM 2.0 on the per-particle landmarks.
//! Against a known map (localisation) it is the filter above.
//!
//! With `use_features = false` in the front end the same filter is the IMU-only particle filter
//! of the paper's baselines (§4.1): prediction and noise, no weighting.
//!
//! The randomness is a [`SeededRng`]: the same seed and input give the same output, bit for
//! bit. All buffers are sized at construction (`N` particles, up to `max_observations`
//! matches); an update allocates nothing (checked by a counting allocator in
//! `tests/alloc_free.rs`), on the default SLAM pose step (the shared MSCKF part, its
//! workspace preallocated) as on the FastSLAM 2.0 step (`SlamParams::msckf = false`).
//!
//! [`PfStage`] is the stage: the time-merged stream of IMU samples and track updates in,
//! [`PoseEstimate`](super::vio::PoseEstimate)s out.

pub mod cow;
pub mod kde;
pub mod log_sum_exp;
pub mod packed;
pub mod proposal;
pub mod resample;
pub mod slam;

use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{Matrix6, Quaternion, UnitQuaternion, Vector3, Vector6};

use self::kde::{KdeParams, Kernel};
use self::packed::PackedObservations;
use self::proposal::{FeaturePose, FeatureTerm, ProposalParams, feature_pose};
use self::resample::{Resampling, effective_sample_size, resample};
use self::slam::{ParticleMaps, SlamParams};
use super::camera::PinholeCamera;
use super::imu::{NavState, gravity_world};
use super::vio::{MatchedObservation, VioFilter, VioParams, VioStage};
use crate::event::Timestamp;
use crate::params::ParamError;
use crate::rng::SeededRng;

/// Standard deviations of the initial particle cloud around the initial state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialSpread {
    /// Position, m. Default 0.005.
    pub position: f64,
    /// Velocity, m/s. Default 0.02.
    pub velocity: f64,
    /// Attitude, rad. Default 0.2° (0.0035).
    pub attitude: f64,
    /// Gyro bias, rad/s. Default 0.005 (0.3 °/s).
    pub gyro_bias: f64,
    /// Accelerometer bias, m/s². Default 0.05.
    pub accel_bias: f64,
}

impl Default for InitialSpread {
    fn default() -> Self {
        InitialSpread {
            position: 0.005,
            velocity: 0.02,
            attitude: 0.2f64.to_radians(),
            gyro_bias: 0.005,
            accel_bias: 0.05,
        }
    }
}

/// Parameters of the [`ParticleFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PfParams {
    /// Number of particles `N`. Default 64 (paper 000 Table: 64 in the simulated warehouse).
    pub particles: usize,
    /// Resampling scheme. Default systematic (§3.2).
    pub resampling: Resampling,
    /// `N_thr / N`: resample when `N_eff < resample_threshold · N`. Default 0.5.
    pub resample_threshold: f64,
    /// `Σ_move` position density, m/√s. Default 0.02.
    pub sigma_position: f64,
    /// `Σ_move` velocity density, m/s/√s. Default 0.05.
    pub sigma_velocity: f64,
    /// `Σ_move` attitude density, rad/√s. Default 0.3°/√s.
    pub sigma_attitude: f64,
    /// `Σ_move` gyro-bias density, rad/s/√s. Default 2·10⁻⁴.
    pub sigma_gyro_bias: f64,
    /// `Σ_move` accelerometer-bias density, m/s²/√s. Default 2·10⁻³.
    pub sigma_accel_bias: f64,
    /// The initial cloud.
    pub initial: InitialSpread,
    /// KDE likelihood (§3.4).
    pub kde: KdeParams,
    /// Hybrid proposal (§3.3).
    pub proposal: ProposalParams,
    /// Matched observations per update at most (more are ignored). Default 256.
    pub max_observations: usize,
    /// Seed of the filter's random source. Default 1.
    pub seed: u64,
    /// Per-particle landmark maps for SLAM ([`slam`]).
    pub slam: SlamParams,
}

impl Default for PfParams {
    fn default() -> Self {
        PfParams {
            particles: 64,
            resampling: Resampling::Systematic,
            resample_threshold: 0.5,
            sigma_position: 0.02,
            sigma_velocity: 0.05,
            sigma_attitude: 0.3f64.to_radians(),
            sigma_gyro_bias: 2e-4,
            sigma_accel_bias: 2e-3,
            initial: InitialSpread::default(),
            kde: KdeParams::default(),
            proposal: ProposalParams::default(),
            max_observations: 256,
            seed: 1,
            slam: SlamParams::default(),
        }
    }
}

impl PfParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.particles == 0 {
            return Err(ParamError::new("pf", "particles", 0, "> 0"));
        }
        if !(self.resample_threshold > 0.0 && self.resample_threshold <= 1.0) {
            return Err(ParamError::new(
                "pf",
                "resample_threshold",
                self.resample_threshold,
                "in (0, 1]",
            ));
        }
        for (name, v) in [
            ("sigma_position", self.sigma_position),
            ("sigma_velocity", self.sigma_velocity),
            ("sigma_attitude", self.sigma_attitude),
            ("sigma_gyro_bias", self.sigma_gyro_bias),
            ("sigma_accel_bias", self.sigma_accel_bias),
            ("initial.position", self.initial.position),
            ("initial.velocity", self.initial.velocity),
            ("initial.attitude", self.initial.attitude),
            ("initial.gyro_bias", self.initial.gyro_bias),
            ("initial.accel_bias", self.initial.accel_bias),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(ParamError::new("pf", name, v, "≥ 0"));
            }
        }
        if self.max_observations == 0 {
            return Err(ParamError::new("pf", "max_observations", 0, "> 0"));
        }
        self.kde.validate()?;
        self.slam.validate()?;
        self.proposal.validate()
    }
}

/// Counts and last values, for diagnostics and reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PfStats {
    /// Measurement steps with observations.
    pub updates: u64,
    /// Resampling events.
    pub resamples: u64,
    /// Particles drawn from the feature term of the proposal.
    pub feature_draws: u64,
    /// Steps with a feature pose.
    pub feature_poses: u64,
    /// λ of the last step.
    pub last_lambda: f64,
    /// `N_eff` after the last weighting.
    pub last_neff: f64,
    /// Sum of λ over the steps with observations (mean λ = this / updates).
    pub lambda_sum: f64,
}

/// A standard normal pair (Marsaglia's polar method).
#[inline]
fn normal_pair(rng: &mut SeededRng) -> (f64, f64) {
    loop {
        let u = 2.0 * rng.unit() - 1.0;
        let v = 2.0 * rng.unit() - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            let f = libm::sqrt(-2.0 * libm::log(s) / s);
            return (u * f, v * f);
        }
    }
}

#[inline]
fn normals<const K: usize>(rng: &mut SeededRng) -> [f64; K] {
    let mut z = [0.0; K];
    let mut k = 0;
    while k < K {
        let (a, b) = normal_pair(rng);
        z[k] = a;
        if k + 1 < K {
            z[k + 1] = b;
        }
        k += 2;
    }
    z
}

/// `q ⊗ Exp(δθ)` to second order (normalised), for the small perturbations of noise and
/// proposals.
#[inline]
fn perturb(q: &UnitQuaternion<f64>, d: &Vector3<f64>) -> UnitQuaternion<f64> {
    let dq = Quaternion::new(1.0, 0.5 * d.x, 0.5 * d.y, 0.5 * d.z);
    UnitQuaternion::new_normalize(q.into_inner() * dq)
}

/// The rotation error `δθ` with `q = c ⊗ Exp(δθ)` (small-angle form, hemisphere-corrected).
#[inline]
fn rot_error(c: &UnitQuaternion<f64>, q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let d = c.inverse() * q;
    let s = if d.w < 0.0 { -2.0 } else { 2.0 };
    Vector3::new(d.i, d.j, d.k) * s
}

/// The particle filter; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct ParticleFilter {
    params: PfParams,
    camera: PinholeCamera,
    g_w: Vector3<f64>,
    rng: SeededRng,
    particles: Vec<NavState>,
    spare: Vec<NavState>,
    /// Normalised log-weights.
    log_w: Vec<f64>,
    weights: Vec<f64>,
    parents: Vec<usize>,
    scratch: Vec<f64>,
    kernels: Vec<Kernel>,
    points: Vec<(f64, f64)>,
    /// Per observation: kernel scale on squared normalised residuals (`focal² / 2h²`) and
    /// log-normaliser.
    coef: Vec<(f64, f64)>,
    terms: Vec<f64>,
    /// The step's observations column-wise, for the per-particle likelihood.
    packed: PackedObservations,
    mean: NavState,
    cov: Matrix6<f64>,
    feat_chol: Matrix6<f64>,
    stats: PfStats,
    maps: Option<ParticleMaps>,
    /// A SLAM update (per-particle maps) has run since the last reset.
    slam_started: bool,
}

impl ParticleFilter {
    /// A filter for observations from `camera`; fails if `params` are out of range.
    /// [`reset`](VioFilter::reset) sets the initial state.
    pub fn new(params: PfParams, camera: PinholeCamera) -> Result<Self, ParamError> {
        params.validate()?;
        let n = params.particles;
        let m = params.max_observations;
        let mut pf = ParticleFilter {
            camera,
            g_w: gravity_world(),
            rng: SeededRng::new(params.seed),
            particles: vec![NavState::default(); n],
            spare: vec![NavState::default(); n],
            log_w: vec![-libm::log(n as f64); n],
            weights: vec![1.0 / n as f64; n],
            parents: vec![0; n],
            scratch: vec![0.0; n],
            kernels: vec![Kernel::default(); m],
            points: vec![(0.0, 0.0); m],
            coef: vec![(0.0, 0.0); m],
            terms: vec![0.0; m],
            packed: PackedObservations::new(m),
            mean: NavState::default(),
            cov: Matrix6::zeros(),
            feat_chol: Matrix6::zeros(),
            stats: PfStats::default(),
            maps: params
                .slam
                .per_particle
                .then(|| ParticleMaps::new(n, &params.slam, m, camera)),
            slam_started: false,
            params,
        };
        pf.reset(&NavState::default());
        Ok(pf)
    }

    /// The parameters in use.
    pub fn params(&self) -> &PfParams {
        &self.params
    }

    /// The particles.
    pub fn particles(&self) -> &[NavState] {
        &self.particles
    }

    /// Normalised weights of the particles.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Counts and last values.
    pub fn stats(&self) -> PfStats {
        self.stats
    }

    /// Adds `𝒩(0, Σ_move · dt)` to velocity and biases of particle `i` and returns the pose
    /// noise draw (position, attitude).
    #[inline]
    fn move_noise(&mut self, i: usize, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
        move_noise(&self.params, &mut self.rng, &mut self.particles[i], dt)
    }

    /// Puts every particle at the weighted mean, weights uniform: how SLAM on the FastSLAM 2.0
    /// path starts (see `SlamParams::sample_initial`).
    fn collapse_to_mean(&mut self) {
        self.recompute_estimate();
        let n = self.particles.len();
        let mean = self.mean;
        self.particles.iter_mut().for_each(|x| *x = mean);
        self.log_w
            .iter_mut()
            .for_each(|l| *l = -libm::log(n as f64));
        self.weights.iter_mut().for_each(|w| *w = 1.0 / n as f64);
        self.recompute_estimate();
    }

    fn recompute_estimate(&mut self) {
        let w = &self.weights;
        let mut p = Vector3::zeros();
        let mut v = Vector3::zeros();
        let mut bg = Vector3::zeros();
        let mut ba = Vector3::zeros();
        let q0 = self.particles[0].q.into_inner();
        let mut q = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        for (x, &wi) in self.particles.iter().zip(w) {
            p += x.p * wi;
            v += x.v * wi;
            bg += x.bg * wi;
            ba += x.ba * wi;
            let xq = x.q.into_inner();
            let sign = if xq.dot(&q0) < 0.0 { -wi } else { wi };
            q += xq * sign;
        }
        let mean = NavState {
            p,
            v,
            q: UnitQuaternion::new_normalize(q),
            bg,
            ba,
        };
        let mut cov = Matrix6::zeros();
        for (x, &wi) in self.particles.iter().zip(w) {
            let dp = x.p - mean.p;
            let dth = rot_error(&mean.q, &x.q);
            let d = Vector6::new(dp.x, dp.y, dp.z, dth.x, dth.y, dth.z);
            cov += d * d.transpose() * wi;
        }
        self.mean = mean;
        self.cov = cov;
    }

    fn normalise(&mut self) {
        let max = self.log_w.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            // Every particle impossible (cannot happen with the KDE, which never underflows):
            // fall back to uniform weights rather than NaN.
            let u = -libm::log(self.log_w.len() as f64);
            self.log_w.iter_mut().for_each(|l| *l = u);
        }
        let max = self.log_w.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for (w, l) in self.weights.iter_mut().zip(&self.log_w) {
            *w = libm::exp(l - max);
            sum += *w;
        }
        let log_sum = libm::log(sum);
        for (w, l) in self.weights.iter_mut().zip(self.log_w.iter_mut()) {
            *w /= sum;
            *l -= max + log_sum;
        }
    }

    fn resample_if_needed(&mut self) {
        let n = self.particles.len();
        let neff = effective_sample_size(&self.weights);
        self.stats.last_neff = neff;
        if neff >= self.params.resample_threshold * n as f64 {
            return;
        }
        self.stats.resamples += 1;
        resample(
            self.params.resampling,
            &self.weights,
            &mut self.rng,
            &mut self.parents,
            &mut self.scratch,
        );
        for (dst, &src) in self.spare.iter_mut().zip(&self.parents) {
            *dst = self.particles[src];
        }
        if let Some(maps) = self.maps.as_mut() {
            maps.store.resample(&self.parents);
        }
        core::mem::swap(&mut self.particles, &mut self.spare);
        let u = -libm::log(n as f64);
        self.log_w.iter_mut().for_each(|l| *l = u);
        self.weights.iter_mut().for_each(|w| *w = 1.0 / n as f64);
    }

    /// The measurement step with observations; see the [module docs](self).
    fn weigh(&mut self, obs: &[MatchedObservation], dt: f64) {
        let m = obs.len().min(self.params.max_observations);
        let obs = &obs[..m];
        let focal = self.camera.focal();
        // Predicted mean and spread (before Σ_move) for the innovation of the λ rule.
        self.recompute_estimate();
        let r_bar = self.mean.q.to_rotation_matrix().into_inner();
        let feat: Option<FeaturePose> =
            feature_pose(obs, &r_bar, &self.mean.p, focal, &self.params.proposal);
        let s = libm::sqrt(dt.max(0.0));
        let sp = (self.params.sigma_position * s).max(1e-9);
        let sa = (self.params.sigma_attitude * s).max(1e-9);
        let mut lambda = 1.0;
        let mut feat_q = UnitQuaternion::identity();
        let feat_p = feat.as_ref().map_or(self.mean.p, |f| f.p);
        // Fused feature term per particle: 𝒩(x̂_IMU,i ⊕ K_f (x̂_feat ⊖ x̂_IMU,i), Σ_fused) with
        // Σ_fused = (Σ_move⁻¹ + Σ_feat⁻¹)⁻¹, K_f = Σ_fused Σ_feat⁻¹ (see `proposal`).
        let mut k_f = Matrix6::zeros();
        let mut chol_fused = Matrix6::zeros();
        let mut chol_fused_inv = Matrix6::identity();
        let mut log_det_fused = 0.0;
        if let Some(f) = &feat {
            self.stats.feature_poses += 1;
            feat_q = UnitQuaternion::from_matrix(&f.r);
            let dp = f.p - self.mean.p;
            let dth = rot_error(&self.mean.q, &feat_q);
            let delta = Vector6::new(dp.x, dp.y, dp.z, dth.x, dth.y, dth.z);
            let mut s_move_inv = Matrix6::zeros();
            let mut s_tot = self.cov + f.cov;
            for k in 0..3 {
                s_tot[(k, k)] += sp * sp;
                s_tot[(k + 3, k + 3)] += sa * sa;
                s_move_inv[(k, k)] = 1.0 / (sp * sp);
                s_move_inv[(k + 3, k + 3)] = 1.0 / (sa * sa);
            }
            let d2 = s_tot
                .try_inverse()
                .map_or(f64::NAN, |si| (delta.transpose() * si * delta)[0]);
            let fused = f.cov.try_inverse().and_then(|sf_inv| {
                let fused = (s_move_inv + sf_inv).try_inverse()?;
                let l = nalgebra::Cholesky::new(fused)?.l();
                Some((fused * sf_inv, l))
            });
            self.feat_chol = f.chol;
            if let Some((k, l)) = fused {
                lambda = self.params.proposal.lambda(d2);
                k_f = k;
                chol_fused = l;
                chol_fused_inv = l.try_inverse().unwrap_or_else(Matrix6::identity);
                log_det_fused = (0..6).map(|k| libm::log(l[(k, k)])).sum();
            }
        }
        self.stats.last_lambda = lambda;
        self.stats.lambda_sum += lambda;
        self.stats.updates += 1;
        let log_det_imu = 3.0 * libm::log(sp) + 3.0 * libm::log(sa);
        let _ = &feat;
        let (ln_l, ln_1l) = (libm::log(lambda), libm::log(1.0 - lambda));
        // Kernels from the feature layout (once per step).
        for (pt, o) in self.points.iter_mut().zip(obs) {
            *pt = o.px;
        }
        kde::adaptive_kernels(&self.points[..m], &self.params.kde, &mut self.kernels[..m]);
        let r_bar_t = r_bar.transpose();
        let widen = self.params.kde.landmark_uncertainty;
        for ((c, k), o) in self.coef.iter_mut().zip(&self.kernels[..m]).zip(obs) {
            let k = if widen {
                // Landmark covariance across the line of sight, projected at the mean pose.
                let w = o.world - self.mean.p;
                let z = o.camera_point(&r_bar_t, &self.mean.p).z.max(0.05);
                let along = (w.transpose() * o.world_cov * w)[0] / w.norm_squared().max(1e-12);
                let perp = 0.5 * (o.world_cov.trace() - along);
                k.widened(perp * focal * focal / (z * z))
            } else {
                *k
            };
            *c = (k.inv2h2 * focal * focal, k.log_norm);
        }
        self.packed.fill(obs, &self.coef[..m]);
        for i in 0..self.particles.len() {
            let pred = self.particles[i];
            let (np, na) = self.move_noise(i, dt);
            let from_features = lambda < 1.0 && !self.rng.chance(lambda);
            // Pull of the feature pose on this particle's prediction.
            let pull = if lambda < 1.0 {
                let dp = feat_p - pred.p;
                let da = rot_error(&pred.q, &feat_q);
                k_f * Vector6::new(dp.x, dp.y, dp.z, da.x, da.y, da.z)
            } else {
                Vector6::zeros()
            };
            let global = self.params.proposal.feature_term == FeatureTerm::Global;
            let (p, q) = if from_features && global {
                self.stats.feature_draws += 1;
                let z: [f64; 6] = normals(&mut self.rng);
                let d = self.feat_chol * Vector6::from(z);
                (
                    feat_p + Vector3::new(d[0], d[1], d[2]),
                    perturb(&feat_q, &Vector3::new(d[3], d[4], d[5])),
                )
            } else if from_features {
                self.stats.feature_draws += 1;
                let z: [f64; 6] = normals(&mut self.rng);
                let d = pull + chol_fused * Vector6::from(z);
                (
                    pred.p + Vector3::new(d[0], d[1], d[2]),
                    perturb(&pred.q, &Vector3::new(d[3], d[4], d[5])),
                )
            } else {
                (pred.p + np, perturb(&pred.q, &na))
            };
            // Importance correction of the mixture (pose part):
            // −ln(λ + (1 − λ) 𝒩_fused(x) / 𝒩_IMU(x)).
            let mut corr = 0.0;
            if lambda < 1.0 && !global {
                let dp = p - pred.p;
                let da = rot_error(&pred.q, &q);
                let log_imu =
                    -0.5 * ((dp / sp).norm_squared() + (da / sa).norm_squared()) - log_det_imu;
                let off = Vector6::new(dp.x, dp.y, dp.z, da.x, da.y, da.z) - pull;
                let log_fused = -0.5 * (chol_fused_inv * off).norm_squared() - log_det_fused;
                let x = ln_1l + log_fused - log_imu;
                let hi = ln_l.max(x);
                corr = -(hi + libm::log(libm::exp(ln_l - hi) + libm::exp(x - hi)));
            }
            let x = &mut self.particles[i];
            x.p = p;
            x.q = q;
            // KDE likelihood over pixel residuals, each from the pose at its own time: the
            // kernel exponents over the packed observations (focal² folded into the kernel
            // scale), then their log-mean-exp (`kde::log_likelihood`, column-wise).
            let r_t = q.to_rotation_matrix().into_inner().transpose();
            let ll = self.packed.log_likelihood(&r_t, &p);
            self.log_w[i] += corr + ll;
        }
        self.normalise();
        self.resample_if_needed();
        self.recompute_estimate();
    }
}

impl VioFilter for ParticleFilter {
    fn reset(&mut self, state: &NavState) {
        self.rng = SeededRng::new(self.params.seed);
        let n = self.particles.len();
        let s = self.params.initial;
        for i in 0..n {
            let z: [f64; 15] = normals(&mut self.rng);
            let v3 = |k: usize| Vector3::new(z[k], z[k + 1], z[k + 2]);
            self.particles[i] = NavState {
                p: state.p + v3(0) * s.position,
                v: state.v + v3(3) * s.velocity,
                q: perturb(&state.q, &(v3(6) * s.attitude)),
                bg: state.bg + v3(9) * s.gyro_bias,
                ba: state.ba + v3(12) * s.accel_bias,
            };
        }
        self.log_w
            .iter_mut()
            .for_each(|l| *l = -libm::log(n as f64));
        self.weights.iter_mut().for_each(|w| *w = 1.0 / n as f64);
        self.stats = PfStats::default();
        self.slam_started = false;
        if let Some(maps) = self.maps.as_mut() {
            maps.store.clear();
            maps.vehicle_reset(state);
        }
        self.recompute_estimate();
    }

    fn propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) {
        for x in &mut self.particles {
            x.propagate(accel, gyro, dt, &self.g_w);
        }
        if let Some(maps) = self.maps.as_mut() {
            maps.vehicle_propagate(accel, gyro, dt);
        }
    }

    fn update(&mut self, observations: &[MatchedObservation], dt: f64) {
        if observations.is_empty() {
            // In SLAM (per-particle maps) the prediction-only step diffuses with the SLAM
            // path's `roughen` densities, not with `Σ_move`: those are sized for localisation,
            // where the absolute pose is observed and diffusion is corrected; in SLAM they
            // are drift in the unobserved directions (on a noise-free synthetic flight with
            // one particle, 10 s: 2.1 / 5.2 cm with `Σ_move`, 1.8 / 1.0 cm without).
            let params = if self.slam_started {
                PfParams {
                    sigma_position: self.params.slam.roughen[0],
                    sigma_attitude: self.params.slam.roughen[1],
                    sigma_velocity: self.params.slam.roughen[2],
                    ..self.params
                }
            } else {
                self.params
            };
            for i in 0..self.particles.len() {
                let (np, na) = move_noise(&params, &mut self.rng, &mut self.particles[i], dt);
                let x = &mut self.particles[i];
                x.p += np;
                x.q = perturb(&x.q, &na);
            }
            self.recompute_estimate();
        } else if self.maps.is_some() && observations.iter().all(|o| o.slot.is_some()) {
            // SLAM on the per-particle maps; with any known landmark (localisation) the
            // shared map's estimates below.
            if !self.slam_started {
                self.slam_started = true;
                if self.params.slam.pose_proposal && !self.params.slam.sample_initial {
                    self.collapse_to_mean();
                }
            }
            if self.params.slam.pose_proposal {
                self.weigh_slam2(observations, dt);
            } else {
                self.weigh_slam(observations, dt);
            }
        } else {
            self.weigh(observations, dt);
        }
    }

    fn estimate(&self) -> (NavState, Matrix6<f64>) {
        // With the shared MSCKF part (Rao-Blackwellised SLAM, `pf::slam`) each particle is a
        // Gaussian around its offset from the Gaussian part's nominal state. Weighed
        // (`weigh_mature`), the particles are the posterior's mixture, whose covariance is
        // their spread plus the Gaussian part's pose covariance. Not weighed (the default),
        // their offsets are roughening draws that no measurement selects or corrects: the
        // spread is injected noise, not posterior uncertainty, and grows without bound, so the
        // covariance of the estimate is the Gaussian part's, which the measurements do correct
        // (see the `pf::slam` module docs, "The reported covariance").
        match self.maps.as_ref().and_then(|m| m.msckf()) {
            Some(ms) if self.slam_started && self.params.slam.weigh_mature => {
                (self.mean, self.cov + ms.estimate().1)
            }
            Some(ms) if self.slam_started => (self.mean, ms.estimate().1),
            _ => (self.mean, self.cov),
        }
    }

    fn name(&self) -> &'static str {
        "pf"
    }

    fn own_landmarks(&self) -> bool {
        self.maps.is_some()
    }
}

/// The particle-filter stage (spec name `pf`): [`VioStage`] over a [`ParticleFilter`].
pub type PfStage = VioStage<ParticleFilter>;

/// Builds a [`PfStage`] starting at `initial` at `t0`.
pub fn pf_stage(
    pf: PfParams,
    vio: VioParams,
    camera: PinholeCamera,
    initial: NavState,
    t0: Timestamp,
) -> Result<PfStage, ParamError> {
    VioStage::new(ParticleFilter::new(pf, camera)?, camera, vio, initial, t0)
}

/// The IMU-only particle filter of the paper's baselines: the same filter, features unused.
pub fn imu_only_pf_stage(
    pf: PfParams,
    vio: VioParams,
    camera: PinholeCamera,
    initial: NavState,
    t0: Timestamp,
) -> Result<PfStage, ParamError> {
    pf_stage(
        pf,
        VioParams {
            use_features: false,
            ..vio
        },
        camera,
        initial,
        t0,
    )
}

/// Adds `𝒩(0, Σ_move · dt)` to the velocity and biases of `x` and returns the pose noise draw
/// (position, attitude) — fifteen normals in a fixed order, so that a seed gives one sequence.
/// A function of the fields it needs, so that a caller holding other borrows of the filter
/// (the SLAM update) can call it.
#[inline]
pub(super) fn move_noise(
    p: &PfParams,
    rng: &mut SeededRng,
    x: &mut NavState,
    dt: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let s = libm::sqrt(dt.max(0.0));
    let (sv, sbg, sba) = (
        p.sigma_velocity * s,
        p.sigma_gyro_bias * s,
        p.sigma_accel_bias * s,
    );
    let (sp, sa) = (p.sigma_position * s, p.sigma_attitude * s);
    let z: [f64; 15] = normals(rng);
    x.v += Vector3::new(z[0], z[1], z[2]) * sv;
    x.bg += Vector3::new(z[3], z[4], z[5]) * sbg;
    x.ba += Vector3::new(z[6], z[7], z[8]) * sba;
    (
        Vector3::new(z[9], z[10], z[11]) * sp,
        Vector3::new(z[12], z[13], z[14]) * sa,
    )
}
