//! The FastSLAM particle filter: predict with the controls, update with the observations,
//! resample when degenerate.

use alloc::vec::Vec;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use super::hinf::{HInfOutcome, hinf_update_rinv};
use super::landmark::{Landmark, ekf_update};
use super::linalg::{LogGaussSum, chol2, inv2_spd, mahalanobis2, psd_factor3, sym3};
use super::map::LandmarkMap;
use super::model::{Observation, innovation, predict_observation, wrap_angle};
use super::params::{FastSlamParams, LandmarkUpdate, Proposal};
use super::pso::{PsoScratch, pso_ga_sampling};
use super::resample::{effective_sample_size, normalise_log_weights, systematic};
use crate::params::ParamError;
use crate::rng::SeededRng;

/// One hypothesis: a robot pose and the map built along its trajectory.
#[derive(Clone, Debug)]
pub struct Particle {
    /// `[x, y, θ]`.
    pub pose: Vector3<f64>,
    /// FastSLAM 2.0: covariance of the pose predicted since the proposal was last drawn (the
    /// particle's pose is the mean of that prediction). Zero for FastSLAM 1.0.
    pub pose_cov: Matrix3<f64>,
    /// Unnormalised log-weight.
    pub log_weight: f64,
    /// The landmarks, shared copy-on-write with the particles it was resampled with.
    pub map: LandmarkMap,
}

/// The filter's pose estimate: weighted mean (circular mean of the heading) and the mixture
/// covariance `Σ_i w_i (P_i + d_i d_iᵀ)`, `d_i` the particle's deviation from the mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEstimate {
    /// `[x, y, θ]`.
    pub mean: Vector3<f64>,
    /// 3×3 covariance.
    pub cov: Matrix3<f64>,
}

/// Counters of what the filter did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FastSlamStats {
    /// Control steps ([`FastSlam::predict`]).
    pub predictions: u64,
    /// Updates with at least one observation.
    pub updates: u64,
    /// Observations processed (per update, not per particle).
    pub observations: u64,
    /// Landmarks first seen (per update, not per particle).
    pub new_landmarks: u64,
    /// Resamplings.
    pub resamplings: u64,
    /// H∞ landmark updates applied, summed over particles.
    pub hinf_updates: u64,
    /// H∞ updates where `J` was not positive definite and the `θ = 0` update was used instead.
    pub hinf_fallbacks: u64,
    /// PSO/GA passes (paper 003 §4.1), summed over updates.
    pub pso_iterations: u64,
    /// Particles replaced by a GA new particle.
    pub pso_replacements: u64,
    /// Per-particle observations skipped as degenerate (landmark on the robot, or a numerically
    /// unusable innovation covariance).
    pub degenerate: u64,
}

/// A Rao-Blackwellised particle filter for landmark SLAM — FastSLAM 1.0 and 2.0, with EKF or
/// H∞ landmark filters and optional PSO/GA sampling; see the [module docs](super).
#[derive(Clone, Debug)]
pub struct FastSlam {
    params: FastSlamParams,
    control_factor: Matrix2<f64>,
    theta: f64,
    weighting: Matrix2<f64>,
    margin: f64,
    /// `R⁻¹`, for the H∞ update.
    obs_info: Matrix2<f64>,
    particles: Vec<Particle>,
    rng: SeededRng,
    stats: FastSlamStats,
    scratch: Scratch,
}

#[derive(Clone, Debug, Default)]
struct Scratch {
    log_w: Vec<f64>,
    prior_log_w: Vec<f64>,
    weights: Vec<f64>,
    indices: Vec<usize>,
    spare: Vec<Particle>,
    poses: Vec<Vector3<f64>>,
    pso: PsoScratch,
    /// PSO/GA sampling: the observation predictions of particle `i`'s last Eq. (10)
    /// evaluation, `observations.len()` per particle, made at `predicted_at[i]`.
    predictions: Vec<Option<CachedPrediction>>,
    predicted_at: Vec<Vector3<f64>>,
    /// The step's observation indices grouped by the leaf of the map that holds their
    /// landmark (in order within a group), so that a map update copies and visits each leaf
    /// once.
    order: Vec<usize>,
    /// Per observation: whether its landmark was not mapped when its leaf was updated.
    pending: Vec<bool>,
    /// FastSLAM 1.0: the weight terms of one particle's observations, summed in order.
    terms: Vec<Option<(f64, f64)>>,
}

/// An observation predicted from a pose for a landmark at `mean` (the parts the landmark
/// update needs), kept so that the map update after PSO/GA sampling need not predict again
/// when the particle's pose and the landmark are still the ones it was predicted for.
#[derive(Clone, Copy, Debug)]
struct CachedPrediction {
    mean: Vector2<f64>,
    z: Vector2<f64>,
    g_m: Matrix2<f64>,
}

/// The landmark filter: `R`, and the H∞ update's constants for H∞ landmarks (EKF: `None`).
#[derive(Clone, Copy, Debug)]
struct LandmarkFilter {
    obs_cov: Matrix2<f64>,
    hinf: Option<HInfConsts>,
}

/// The H∞ update's constants: `θ`, `S̄`, `ρ` and `R⁻¹`.
#[derive(Clone, Copy, Debug)]
struct HInfConsts {
    theta: f64,
    weighting: Matrix2<f64>,
    margin: f64,
    obs_info: Matrix2<f64>,
}

/// Whether two vectors hold the same bits (so that a function of them gives the same result).
#[inline]
fn same_bits<const D: usize>(a: &nalgebra::SVector<f64, D>, b: &nalgebra::SVector<f64, D>) -> bool {
    a.iter()
        .zip(b.iter())
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

impl FastSlam {
    /// A filter with every particle at `initial_pose` (known exactly, as in the simulations),
    /// randomness from `seed`.
    pub fn new(
        params: FastSlamParams,
        initial_pose: Vector3<f64>,
        seed: u64,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        let control_factor = chol2(&params.control_cov)
            .ok_or_else(|| ParamError::new("fastslam", "control_cov", "", "positive definite"))?;
        let (theta, weighting, margin) = match params.landmark_update {
            LandmarkUpdate::HInf(h) => (h.theta(), h.weighting, h.margin),
            LandmarkUpdate::Ekf => (0.0, Matrix2::zeros(), 0.0),
        };
        let obs_info = inv2_spd(&params.obs_cov)
            .ok_or_else(|| ParamError::new("fastslam", "obs_cov", "", "positive definite"))?;
        let particle = Particle {
            pose: Vector3::new(
                initial_pose[0],
                initial_pose[1],
                wrap_angle(initial_pose[2]),
            ),
            pose_cov: Matrix3::zeros(),
            log_weight: 0.0,
            map: LandmarkMap::new(),
        };
        Ok(FastSlam {
            particles: alloc::vec![particle; params.particles],
            params,
            control_factor,
            theta,
            weighting,
            margin,
            obs_info,
            rng: SeededRng::new(seed),
            stats: FastSlamStats::default(),
            scratch: Scratch::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &FastSlamParams {
        &self.params
    }

    /// The particles.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// What the filter did so far.
    pub fn stats(&self) -> &FastSlamStats {
        &self.stats
    }

    /// One control step then, if there are any, the observations made at its end.
    pub fn step(&mut self, u: &nalgebra::Vector2<f64>, dt: f64, observations: &[Observation]) {
        self.predict(u, dt);
        self.update(observations);
    }

    /// Moves every particle by the control `u` applied for `dt` seconds.
    ///
    /// FastSLAM 1.0 samples the motion model: each particle's control gets its own noise
    /// `~ N(0, control_cov)`. FastSLAM 2.0 propagates each particle's mean and accumulates the
    /// covariance `P ← F_x P F_xᵀ + F_u Σ_u F_uᵀ`; the pose is drawn at the next update, from
    /// the proposal that also conditions on the observations (so controls faster than
    /// observations, as in paper 003's 50 Hz / 10 Hz setting, are handled exactly).
    pub fn predict(&mut self, u: &nalgebra::Vector2<f64>, dt: f64) {
        self.stats.predictions += 1;
        let model = self.params.motion;
        match self.params.proposal {
            Proposal::MotionModel => {
                for p in &mut self.particles {
                    let n = nalgebra::Vector2::new(self.rng.normal(), self.rng.normal());
                    let noisy = u + self.control_factor * n;
                    p.pose = model.predict(&p.pose, &noisy, dt);
                }
            }
            Proposal::Observation => {
                let cu = self.params.control_cov;
                for p in &mut self.particles {
                    let (fx, fu) = model.jacobians(&p.pose, u, dt);
                    p.pose_cov =
                        sym3(&(fx * p.pose_cov * fx.transpose() + fu * cu * fu.transpose()));
                    p.pose = model.predict(&p.pose, u, dt);
                }
            }
        }
    }

    /// Incorporates the observations made at the current pose, then resamples if the set
    /// has degenerated: [`incorporate`](Self::incorporate) then
    /// [`resample_if_degenerate`](Self::resample_if_degenerate).
    pub fn update(&mut self, observations: &[Observation]) {
        if self.incorporate(observations) {
            self.resample_if_degenerate();
        }
    }

    /// Incorporates the observations made at the current pose (nothing happens for none):
    /// draws poses (FastSLAM 2.0), weights the particles, runs PSO/GA sampling if configured,
    /// and updates or creates the observed landmarks in every particle's map. Does not
    /// resample, so that [`estimate`](Self::estimate) can use the weighted set. Returns whether
    /// there was anything to incorporate.
    pub fn incorporate(&mut self, observations: &[Observation]) -> bool {
        if observations.is_empty() {
            return false;
        }
        self.stats.updates += 1;
        self.stats.observations += observations.len() as u64;
        self.stats.new_landmarks += observations
            .iter()
            .filter(|o| self.particles[0].map.get(o.id).is_none())
            .count() as u64;
        let k = observations.len();
        let s = &mut self.scratch;
        s.order.clear();
        s.order.extend(0..k);
        s.order
            .sort_unstable_by_key(|&j| (LandmarkMap::leaf_key(observations[j].id), j));
        s.pending.clear();
        s.pending.resize(k, false);
        match self.params.proposal {
            Proposal::MotionModel => {
                let lf = self.landmark_filter();
                let s = &mut self.scratch;
                s.terms.clear();
                s.terms.resize(k, None);
                for p in &mut self.particles {
                    update_map(
                        &mut p.map,
                        &p.pose,
                        observations,
                        &s.order,
                        &lf,
                        None,
                        Some(&mut s.terms),
                        &mut s.pending,
                        &mut self.stats,
                    );
                    // The weight terms in the observations' order.
                    let mut lw = LogGaussSum::new();
                    for &(m, det) in s.terms.iter().flatten() {
                        lw.add_terms(m, det);
                    }
                    p.log_weight += lw.total();
                }
            }
            Proposal::Observation => self.update_fastslam2(observations),
        }
        self.normalise_weights();
        true
    }

    fn update_fastslam2(&mut self, observations: &[Observation]) {
        let r = self.params.obs_cov;
        let lf = self.landmark_filter();
        let any_known = observations
            .iter()
            .any(|o| self.particles.iter().any(|p| p.map.get(o.id).is_some()));
        let pso = self.params.pso.filter(|_| any_known);
        let Some(pso) = pso else {
            // Draw every pose from its proposal, weight it with FastSLAM 2.0's weight, and
            // update its map (one particle at a time, so its map stays in cache).
            for p in &mut self.particles {
                let (pose, lw) =
                    sample_proposal(p, observations, &r, true, &mut self.rng, &mut self.stats);
                p.pose = pose;
                p.pose_cov = Matrix3::zeros();
                p.log_weight += lw;
                let s = &mut self.scratch;
                update_map(
                    &mut p.map,
                    &p.pose,
                    observations,
                    &s.order,
                    &lf,
                    None,
                    None,
                    &mut s.pending,
                    &mut self.stats,
                );
            }
            return;
        };
        // PSO/GA sampling follows the draws, and weights by Eq. (10) instead.
        for p in &mut self.particles {
            let (pose, _) =
                sample_proposal(p, observations, &r, false, &mut self.rng, &mut self.stats);
            p.pose = pose;
            p.pose_cov = Matrix3::zeros();
        }
        let n = self.particles.len();
        let k = observations.len();
        let s = &mut self.scratch;
        s.poses.clear();
        s.poses.extend(self.particles.iter().map(|p| p.pose));
        s.log_w.clear();
        s.log_w.resize(n, 0.0);
        s.prior_log_w.clear();
        s.prior_log_w
            .extend(self.particles.iter().map(|p| p.log_weight));
        s.predictions.clear();
        s.predictions.resize(n * k, None);
        s.predicted_at.clear();
        s.predicted_at.resize(n, Vector3::repeat(f64::NAN));
        let particles = &self.particles;
        let predictions = &mut s.predictions;
        let predicted_at = &mut s.predicted_at;
        let mut degenerate = 0;
        let outcome = pso_ga_sampling(
            &mut s.poses,
            &mut s.log_w,
            &s.prior_log_w,
            |i, pose| {
                let (l, bad) = observations_log_likelihood(
                    pose,
                    &particles[i].map,
                    observations,
                    &r,
                    &mut predictions[i * k..(i + 1) * k],
                );
                predicted_at[i] = *pose;
                degenerate += bad;
                l
            },
            &pso,
            &mut self.rng,
            &mut s.pso,
        );
        self.stats.degenerate += degenerate;
        self.stats.pso_iterations += u64::from(outcome.iterations);
        self.stats.pso_replacements += u64::from(outcome.replacements);
        for (i, (p, (pose, lw))) in self
            .particles
            .iter_mut()
            .zip(s.poses.iter().zip(&s.log_w))
            .enumerate()
        {
            p.pose = *pose;
            p.log_weight = *lw;
            // The predictions still hold if the pose is the one they were made at (a GA new
            // particle's is not).
            let cached =
                same_bits(&s.predicted_at[i], pose).then(|| &s.predictions[i * k..(i + 1) * k]);
            // FastSLAM 2.0 weighted the particle already (Eq. 10).
            update_map(
                &mut p.map,
                &p.pose,
                observations,
                &s.order,
                &lf,
                cached,
                None,
                &mut s.pending,
                &mut self.stats,
            );
        }
    }

    /// The landmark filter's constants.
    fn landmark_filter(&self) -> LandmarkFilter {
        LandmarkFilter {
            obs_cov: self.params.obs_cov,
            hinf: matches!(self.params.landmark_update, LandmarkUpdate::HInf(_)).then_some(
                HInfConsts {
                    theta: self.theta,
                    weighting: self.weighting,
                    margin: self.margin,
                    obs_info: self.obs_info,
                },
            ),
        }
    }

    /// Shifts the log-weights so that the largest is 0 (they never overflow over long runs).
    fn normalise_weights(&mut self) {
        let max = self
            .particles
            .iter()
            .map(|p| p.log_weight)
            .filter(|l| l.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            for p in &mut self.particles {
                p.log_weight = if p.log_weight.is_finite() {
                    p.log_weight - max
                } else {
                    f64::NEG_INFINITY
                };
            }
        } else {
            for p in &mut self.particles {
                p.log_weight = 0.0;
            }
        }
    }

    /// The effective sample size of the current weights, `1 / Σ w_i²`.
    pub fn effective_sample_size(&self) -> f64 {
        effective_sample_size(&self.weights())
    }

    /// Resamples (systematic) if `N_eff < resample_threshold · N`; returns whether it did.
    /// Resampled particles share their maps with the particle they copy.
    pub fn resample_if_degenerate(&mut self) -> bool {
        let n = self.particles.len();
        let s = &mut self.scratch;
        s.log_w.clear();
        s.log_w.extend(self.particles.iter().map(|p| p.log_weight));
        normalise_log_weights(&s.log_w, &mut s.weights);
        if effective_sample_size(&s.weights) >= self.params.resample_threshold * n as f64 {
            return false;
        }
        self.stats.resamplings += 1;
        systematic(&s.weights, n, &mut self.rng, &mut s.indices);
        s.spare.clear();
        s.spare
            .extend(s.indices.iter().map(|&i| self.particles[i].clone()));
        core::mem::swap(&mut self.particles, &mut s.spare);
        for p in &mut self.particles {
            p.log_weight = 0.0;
        }
        s.spare.clear();
        true
    }

    /// Normalised particle weights.
    pub fn weights(&self) -> Vec<f64> {
        let lw: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        let mut w = Vec::with_capacity(lw.len());
        normalise_log_weights(&lw, &mut w);
        w
    }

    /// The index of the particle with the largest weight.
    pub fn best_particle(&self) -> usize {
        (0..self.particles.len())
            .max_by(|&a, &b| {
                self.particles[a]
                    .log_weight
                    .total_cmp(&self.particles[b].log_weight)
            })
            .unwrap_or(0)
    }

    /// The pose estimate of the particle set (no allocation).
    pub fn estimate(&self) -> PoseEstimate {
        let max = self
            .particles
            .iter()
            .map(|p| p.log_weight)
            .filter(|l| l.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        let weight = |p: &Particle| {
            if max.is_finite() && p.log_weight.is_finite() {
                libm::exp(p.log_weight - max)
            } else if max.is_finite() {
                0.0
            } else {
                1.0
            }
        };
        let (mut total, mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for p in &self.particles {
            let wi = weight(p);
            total += wi;
            x += wi * p.pose[0];
            y += wi * p.pose[1];
            let (si, ci) = libm::sincos(p.pose[2]);
            s += wi * si;
            c += wi * ci;
        }
        let mean = Vector3::new(x / total, y / total, libm::atan2(s, c));
        let mut cov = Matrix3::zeros();
        for p in &self.particles {
            let d = Vector3::new(
                p.pose[0] - mean[0],
                p.pose[1] - mean[1],
                wrap_angle(p.pose[2] - mean[2]),
            );
            cov += (p.pose_cov + d * d.transpose()) * (weight(p) / total);
        }
        PoseEstimate {
            mean,
            cov: sym3(&cov),
        }
    }
}

/// `ln p(z | s, m)`: the likelihood of the observations of mapped landmarks at pose `s` given
/// the map, `Σ_j ln N(z_j; g(s, μ_j), G_θ Σ_j G_θᵀ + R)` (paper 003's Eq. 10), and the number of
/// observations skipped as degenerate. `predictions[j]` receives observation `j`'s prediction
/// (`None` where there is none).
fn observations_log_likelihood(
    pose: &Vector3<f64>,
    map: &LandmarkMap,
    observations: &[Observation],
    r: &Matrix2<f64>,
    predictions: &mut [Option<CachedPrediction>],
) -> (f64, u64) {
    let mut sum = LogGaussSum::new();
    let mut degenerate = 0;
    for (obs, cache) in observations.iter().zip(predictions.iter_mut()) {
        *cache = None;
        let Some(lm) = map.get(obs.id) else {
            continue;
        };
        let ok = predict_observation(pose, &lm.mean).is_some_and(|pred| {
            *cache = Some(CachedPrediction {
                mean: lm.mean,
                z: pred.z,
                g_m: pred.g_m,
            });
            let q = pred.g_m * lm.cov * pred.g_m.transpose() + r;
            sum.add(&innovation(&obs.z(), &pred.z), &q)
        });
        if !ok {
            degenerate += 1;
        }
    }
    (sum.total(), degenerate)
}

/// FastSLAM 2.0's proposal for one particle (Montemerlo et al. 2003; Probabilistic Robotics
/// Table 13.3), taking the observations of mapped landmarks one after the other: with the
/// predicted pose `μ` and its covariance `Σ`, for each observation
/// `ẑ = g(μ, μ_θ)`, `Q = G_θ Σ_θ G_θᵀ + R`, `L = G_s Σ G_sᵀ + Q`, the weight factor
/// `N(z − ẑ; 0, L)` (FastSLAM 2.0's importance weight, the observation's likelihood with the
/// pose marginalised), and the Kalman update `K = Σ G_sᵀ L⁻¹`, `μ ← μ + K (z − ẑ)`,
/// `Σ ← Σ − K L Kᵀ` (the pose covariance `(Σ⁻¹ + G_sᵀ Q⁻¹ G_s)⁻¹` of Montemerlo's
/// information form, without inverting `Σ`, which is singular after one unicycle step). Returns the pose drawn from `N(μ, Σ)` and the
/// log-weight factor (0 unless `weigh`: PSO/GA sampling weights by Eq. 10 instead). With no
/// mapped landmark observed, the draw is from the motion prediction and the factor is 0.
fn sample_proposal(
    p: &Particle,
    observations: &[Observation],
    r: &Matrix2<f64>,
    weigh: bool,
    rng: &mut SeededRng,
    stats: &mut FastSlamStats,
) -> (Vector3<f64>, f64) {
    let mut mu = p.pose;
    let mut sigma = p.pose_cov;
    let mut lw = LogGaussSum::new();
    for obs in observations {
        let Some(lm) = p.map.get(obs.id) else {
            continue;
        };
        let Some(pred) = predict_observation(&mu, &lm.mean) else {
            stats.degenerate += 1;
            continue;
        };
        let q = pred.g_m * lm.cov * pred.g_m.transpose() + r;
        let l = pred.g_s * sigma * pred.g_s.transpose() + q;
        let v = innovation(&obs.z(), &pred.z);
        let Some(l_inv) = inv2_spd(&l) else {
            stats.degenerate += 1;
            continue;
        };
        let sgt = sigma * pred.g_s.transpose();
        let k = sgt * l_inv;
        let mut mu_next = mu + k * v;
        mu_next[2] = wrap_angle(mu_next[2]);
        // Σ − K L Kᵀ = Σ − Σ G_sᵀ L⁻¹ G_s Σ: symmetric by construction.
        let sigma_next = sym3(&(sigma - k * sgt.transpose()));
        if !(mu_next.iter().all(|x| x.is_finite()) && sigma_next.iter().all(|x| x.is_finite())) {
            stats.degenerate += 1;
            continue;
        }
        if weigh {
            lw.add(&v, &l);
        }
        mu = mu_next;
        sigma = sigma_next;
    }
    let a = psd_factor3(&sigma);
    let n = Vector3::new(rng.normal(), rng.normal(), rng.normal());
    let mut pose = mu + a * n;
    pose[2] = wrap_angle(pose[2]);
    (pose, lw.total())
}

/// Updates `map` with the observations made from `pose`, visiting them in `order` (grouped by
/// leaf, [`Scratch::order`]) so that each leaf of the map is copied (if shared) and reached
/// once: every mapped landmark is updated as by [`update_landmark`], the others are created
/// (or, observed again in the same step, updated) by [`map_observation`] in their order. The
/// result is the one of updating in the observations' order: a landmark's updates keep their
/// order and the landmarks' filters are independent. `cached[j]`: observation `j` predicted
/// from `pose`, if known. With `terms`, `terms[j]` receives observation `j`'s weight term
/// (`None` if it has none).
#[allow(clippy::too_many_arguments)]
fn update_map(
    map: &mut LandmarkMap,
    pose: &Vector3<f64>,
    observations: &[Observation],
    order: &[usize],
    lf: &LandmarkFilter,
    cached: Option<&[Option<CachedPrediction>]>,
    mut terms: Option<&mut [Option<(f64, f64)>]>,
    pending: &mut [bool],
    stats: &mut FastSlamStats,
) {
    let weigh = terms.is_some();
    let cache = |j: usize| cached.and_then(|c| c[j].as_ref());
    let mut g = 0;
    while g < order.len() {
        let key = LandmarkMap::leaf_key(observations[order[g]].id);
        let mut end = g + 1;
        while end < order.len() && LandmarkMap::leaf_key(observations[order[end]].id) == key {
            end += 1;
        }
        let group = &order[g..end];
        g = end;
        let mut any_pending = false;
        match map.leaf_mut(observations[group[0]].id) {
            Some(leaf) => {
                for &j in group {
                    let obs = &observations[j];
                    match leaf[LandmarkMap::leaf_slot(obs.id)].as_mut() {
                        Some(lm) => {
                            pending[j] = false;
                            let t = update_landmark(lm, pose, obs, lf, weigh, cache(j), stats);
                            if let Some(terms) = terms.as_deref_mut() {
                                terms[j] = t;
                            }
                        }
                        None => {
                            pending[j] = true;
                            any_pending = true;
                        }
                    }
                }
            }
            None => {
                for &j in group {
                    pending[j] = true;
                }
                any_pending = true;
            }
        }
        if any_pending {
            for &j in group.iter().filter(|&&j| pending[j]) {
                let t = map_observation(map, pose, &observations[j], lf, weigh, cache(j), stats);
                if let Some(terms) = terms.as_deref_mut() {
                    terms[j] = t;
                }
            }
        }
    }
}

/// Updates the observed landmark in `map` from `pose` ([`update_landmark`]), or creates it on
/// its first observation; returns the weight term if `weigh` (nothing for a new landmark).
fn map_observation(
    map: &mut LandmarkMap,
    pose: &Vector3<f64>,
    obs: &Observation,
    lf: &LandmarkFilter,
    weigh: bool,
    cached: Option<&CachedPrediction>,
    stats: &mut FastSlamStats,
) -> Option<(f64, f64)> {
    match map.get_mut(obs.id) {
        Some(lm) => update_landmark(lm, pose, obs, lf, weigh, cached, stats),
        None => {
            match Landmark::initialise(pose, obs, &lf.obs_cov) {
                Some(l) => {
                    map.insert(obs.id, l);
                }
                None => stats.degenerate += 1,
            }
            None
        }
    }
}

/// Updates a mapped landmark with an observation from `pose` (EKF, or H∞ with `lf`'s
/// constants). With `weigh`, first computes the observation's log-likelihood term,
/// `ln N(z; g(s, μ), G_θ Σ G_θᵀ + R)` — FastSLAM 1.0's weight factor — as
/// `(vᵀ Q⁻¹ v, det Q)` for [`LogGaussSum::add_terms`] (none for a degenerate observation, which
/// also leaves the landmark as it was). `cached` is the observation predicted from `pose`, if
/// known; it is used only if the landmark is still at the mean it was predicted for.
fn update_landmark(
    lm: &mut Landmark,
    pose: &Vector3<f64>,
    obs: &Observation,
    lf: &LandmarkFilter,
    weigh: bool,
    cached: Option<&CachedPrediction>,
    stats: &mut FastSlamStats,
) -> Option<(f64, f64)> {
    let r = &lf.obs_cov;
    let (z, g_m) = match cached {
        Some(c) if same_bits(&c.mean, &lm.mean) => (c.z, c.g_m),
        _ => match predict_observation(pose, &lm.mean) {
            Some(pred) => (pred.z, pred.g_m),
            None => {
                stats.degenerate += 1;
                return None;
            }
        },
    };
    let v = innovation(&obs.z(), &z);
    let term = if weigh {
        let q = g_m * lm.cov * g_m.transpose() + r;
        let Some(t) = mahalanobis2(&v, &q) else {
            stats.degenerate += 1;
            return None;
        };
        Some(t)
    } else {
        None
    };
    let updated = if let Some(h) = lf.hinf {
        hinf_update_rinv(lm, &g_m, &v, &h.obs_info, h.theta, &h.weighting, h.margin).map(
            |(l, outcome)| {
                stats.hinf_updates += 1;
                if outcome == HInfOutcome::Fallback {
                    stats.hinf_fallbacks += 1;
                }
                l
            },
        )
    } else {
        ekf_update(lm, &g_m, &v, r)
    };
    match updated {
        Some(l) => *lm = l,
        None => stats.degenerate += 1,
    }
    term
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2x3, Vector2};

    fn setup() -> (Particle, Observation, Matrix2<f64>, Landmark) {
        let lm = Landmark {
            mean: Vector2::new(6.0, 4.0),
            cov: Matrix2::new(0.02, 0.005, 0.005, 0.03),
        };
        let mut map = LandmarkMap::new();
        map.insert(3, lm);
        let p = Particle {
            pose: Vector3::new(1.0, 2.0, 0.3),
            pose_cov: Matrix3::new(0.04, 0.01, 0.0, 0.01, 0.09, 0.005, 0.0, 0.005, 0.01),
            log_weight: 0.0,
            map,
        };
        // What a robot at a slightly different pose would measure.
        let z = predict_observation(&Vector3::new(1.1, 1.9, 0.33), &lm.mean)
            .unwrap()
            .z;
        let obs = Observation {
            range: z[0] + 0.02,
            bearing: z[1] - 0.01,
            id: 3,
        };
        (p, obs, Matrix2::new(0.01, 0.0, 0.0, 0.0004), lm)
    }

    /// The leaf-by-leaf map update (with and without cached predictions) gives the same bits
    /// as updating observation by observation: landmarks, FastSLAM 1.0 weight terms, counters —
    /// with landmarks observed twice in a step, new ones (twice, too), and ids over many leaves.
    #[test]
    fn grouped_map_update_equals_the_sequential_one() {
        let r = Matrix2::new(0.0064, 0.0, 0.0, 0.0049);
        let hinf = HInfConsts {
            theta: 1.0 / 9.0,
            weighting: Matrix2::identity(),
            margin: 0.1,
            obs_info: inv2_spd(&r).unwrap(),
        };
        let mut rng = SeededRng::new(21);
        // Observations of a landmark seen more than once in the step: [new, mapped].
        let mut repeated = [0usize; 2];
        for case in 0..200 {
            let lf = LandmarkFilter {
                obs_cov: r,
                hinf: (case % 2 == 1).then_some(hinf),
            };
            let pose = Vector3::new(rng.unit() * 10.0, rng.unit() * 10.0, rng.unit() * 6.0 - 3.0);
            let mut map = LandmarkMap::new();
            for id in 0..70u32 {
                if rng.chance(0.6) {
                    let c = 0.01 + rng.unit() * 0.5;
                    map.insert(
                        id,
                        Landmark {
                            mean: Vector2::new(rng.unit() * 40.0 - 15.0, rng.unit() * 40.0 - 15.0),
                            cov: Matrix2::new(c, 0.3 * c * rng.unit(), 0.3 * c * rng.unit(), c),
                        },
                    );
                }
            }
            // Symmetric covariances.
            let ids: Vec<u32> = map.iter().map(|(id, _)| id).collect();
            for id in ids {
                let lm = map.get_mut(id).unwrap();
                lm.cov[(0, 1)] = lm.cov[(1, 0)];
            }
            let observations: Vec<Observation> = (0..25 + case % 20)
                .map(|_| {
                    let truth = Vector2::new(rng.unit() * 40.0 - 15.0, rng.unit() * 40.0 - 15.0);
                    let z = predict_observation(&pose, &truth).unwrap().z;
                    Observation {
                        range: z[0] + 0.05 * rng.normal(),
                        bearing: z[1] + 0.05 * rng.normal(),
                        id: rng.below(80) as u32,
                    }
                })
                .collect();
            let k = observations.len();
            for o in &observations {
                if observations.iter().filter(|p| p.id == o.id).count() > 1 {
                    repeated[usize::from(map.get(o.id).is_some())] += 1;
                }
            }
            let mut order: Vec<usize> = (0..k).collect();
            order.sort_unstable_by_key(|&j| (LandmarkMap::leaf_key(observations[j].id), j));
            let mut pending = alloc::vec![false; k];

            let mut seq = map.clone();
            let mut seq_stats = FastSlamStats::default();
            let seq_terms: Vec<Option<(f64, f64)>> = observations
                .iter()
                .map(|o| map_observation(&mut seq, &pose, o, &lf, true, None, &mut seq_stats))
                .collect();

            let mut grouped = map.clone();
            let mut stats = FastSlamStats::default();
            let mut terms = alloc::vec![None; k];
            update_map(
                &mut grouped,
                &pose,
                &observations,
                &order,
                &lf,
                None,
                Some(&mut terms),
                &mut pending,
                &mut stats,
            );
            let bits = |m: &LandmarkMap| -> Vec<(u32, [u64; 6])> {
                m.iter()
                    .map(|(id, l)| {
                        let v = [
                            l.mean[0],
                            l.mean[1],
                            l.cov[(0, 0)],
                            l.cov[(0, 1)],
                            l.cov[(1, 0)],
                            l.cov[(1, 1)],
                        ];
                        (id, v.map(f64::to_bits))
                    })
                    .collect()
            };
            let tbits = |t: &[Option<(f64, f64)>]| -> Vec<Option<(u64, u64)>> {
                t.iter()
                    .map(|t| t.map(|(a, b)| (a.to_bits(), b.to_bits())))
                    .collect()
            };
            assert_eq!(bits(&grouped), bits(&seq), "case {case}");
            assert_eq!(tbits(&terms), tbits(&seq_terms), "case {case}");
            assert_eq!(stats, seq_stats, "case {case}");
            assert_eq!(grouped.len(), seq.len());

            // With the predictions of an Eq. (10) evaluation at the same pose.
            let mut cache = alloc::vec![None; k];
            observations_log_likelihood(&pose, &map, &observations, &r, &mut cache);
            let mut cached = map.clone();
            let mut cached_stats = FastSlamStats::default();
            update_map(
                &mut cached,
                &pose,
                &observations,
                &order,
                &lf,
                Some(&cache),
                None,
                &mut pending,
                &mut cached_stats,
            );
            assert_eq!(bits(&cached), bits(&seq), "case {case}");
            assert_eq!(cached_stats, seq_stats, "case {case}");
        }
        assert!(repeated[0] > 100 && repeated[1] > 100, "{repeated:?}");
    }

    /// Gaussian log-density by nalgebra's general inverse and determinant.
    fn ln_normal(v: &Vector2<f64>, s: &Matrix2<f64>) -> f64 {
        let q = (v.transpose() * s.try_inverse().unwrap() * v)[0];
        -0.5 * q - libm::log(core::f64::consts::TAU) - 0.5 * libm::log(s.determinant())
    }

    #[test]
    fn fastslam2_weight_is_the_marginal_likelihood() {
        let (p, obs, r, lm) = setup();
        let pred = predict_observation(&p.pose, &lm.mean).unwrap();
        let q = pred.g_m * lm.cov * pred.g_m.transpose() + r;
        let l = pred.g_s * p.pose_cov * pred.g_s.transpose() + q;
        let v = innovation(&obs.z(), &pred.z);
        let mut rng = SeededRng::new(1);
        let mut stats = FastSlamStats::default();
        let (_, lw) = sample_proposal(&p, &[obs], &r, true, &mut rng, &mut stats);
        assert!((lw - ln_normal(&v, &l)).abs() < 1e-10, "{lw}");
        // Monte-Carlo: ∫ N(z; g(s, μ), Q) N(s; ŝ, Σ) ds, with the nonlinear g.
        let a = psd_factor3(&p.pose_cov);
        let n = 400_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let s = p.pose + a * Vector3::new(rng.normal(), rng.normal(), rng.normal());
            let ps = predict_observation(&s, &lm.mean).unwrap();
            let qs = ps.g_m * lm.cov * ps.g_m.transpose() + r;
            sum += libm::exp(ln_normal(&innovation(&obs.z(), &ps.z), &qs));
        }
        let mc = libm::log(sum / n as f64);
        assert!((lw - mc).abs() < 0.03, "linearised {lw}, Monte-Carlo {mc}");
    }

    #[test]
    fn fastslam2_proposal_is_the_gaussian_posterior_of_the_pose() {
        let (p, obs, r, lm) = setup();
        // The posterior in information form, computed independently.
        let pred = predict_observation(&p.pose, &lm.mean).unwrap();
        let q = pred.g_m * lm.cov * pred.g_m.transpose() + r;
        let gs: Matrix2x3<f64> = pred.g_s;
        let q_inv = q.try_inverse().unwrap();
        let post_cov = (p.pose_cov.try_inverse().unwrap() + gs.transpose() * q_inv * gs)
            .try_inverse()
            .unwrap();
        let post_mean = p.pose + post_cov * gs.transpose() * q_inv * innovation(&obs.z(), &pred.z);
        let mut rng = SeededRng::new(2);
        let mut stats = FastSlamStats::default();
        let n = 100_000;
        let draws: Vec<Vector3<f64>> = (0..n)
            .map(|_| sample_proposal(&p, &[obs], &r, true, &mut rng, &mut stats).0)
            .collect();
        let mean = draws.iter().sum::<Vector3<f64>>() / n as f64;
        let cov = draws
            .iter()
            .map(|d| (d - mean) * (d - mean).transpose())
            .sum::<Matrix3<f64>>()
            / (n - 1) as f64;
        for i in 0..3 {
            let se = libm::sqrt(post_cov[(i, i)] / n as f64);
            assert!(
                (mean[i] - post_mean[i]).abs() < 5.0 * se,
                "mean {i}: {mean} {post_mean}"
            );
            for j in 0..3 {
                let scale = libm::sqrt(post_cov[(i, i)] * post_cov[(j, j)]);
                assert!(
                    (cov[(i, j)] - post_cov[(i, j)]).abs() < 0.03 * scale,
                    "cov {i}{j}: {cov} {post_cov}"
                );
            }
        }
        // The proposal is tighter than the prediction.
        assert!(post_cov.determinant() < p.pose_cov.determinant());
        assert_eq!(stats, FastSlamStats::default());
    }

    #[test]
    fn fastslam2_without_mapped_landmarks_draws_from_the_prediction() {
        let (mut p, obs, r, _) = setup();
        p.map = LandmarkMap::new();
        let mut rng = SeededRng::new(3);
        let mut stats = FastSlamStats::default();
        let n = 50_000;
        let mut m = Vector3::zeros();
        for _ in 0..n {
            let (s, lw) = sample_proposal(&p, &[obs], &r, true, &mut rng, &mut stats);
            assert_eq!(lw, 0.0);
            m += s;
        }
        m /= n as f64;
        assert!((m - p.pose).norm() < 0.01, "{m}");
    }
}
