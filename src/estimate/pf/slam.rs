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
//! # The update (default: FastSLAM 2.0 path, `ParticleFilter::weigh_slam2`)
//!
//! Each particle's observations of its own converged landmarks (`σ_ρ/ρ < weigh_relative_sigma`)
//! are linearised in its pose error; their information `Λᵢ, ηᵢ` corrects the particle's whole
//! 15-state with the Kalman gain of a **shared vehicle covariance** `P` (one 15 × 15 error-state
//! covariance propagated with the IMU like the EKF baseline's, updated once per frame): the
//! correction reaches velocity and biases through `P`'s cross-covariances, which is what sampling
//! alone could not do — with velocity and biases only sampled, resampling lost their diversity
//! and the gyro bias drifted (genetic drift) while every particle's map followed its own error.
//! The particles then differ by their roughening noise (`roughen`) and their maps, and are
//! weighed by the consistency of their observations with their own landmarks,
//! `ln w += Σ_j ln((1 − ε) e^{−d²_j/2} + ε')` plus the marginal over `P`'s pose block
//! (`marginal_weight`); the landmarks' `−½ ln det S_j` normalisers are left out by default
//! (`normaliser`, which explains why).
//!
//! # Rao-Blackwellised pose step with cloned poses (default: `SlamParams::msckf`)
//!
//! The FastSLAM 2.0 step above uses each particle's converged landmarks as near-fixed points
//! (a 3 × 3 covariance conditioned on the particle's poses, plus `anchor_sigma`), although
//! their errors are correlated with the drifting poses that built them, and the 15 × 15 shared
//! covariance holds none of those poses. The multi-state constraint EKF of the baseline
//! ([`ekf::msckf`](crate::estimate::ekf::msckf)) removed the same defect in the EKF (tuning
//! flights: 51.8 → 10.1 cm). Here the **shared vehicle covariance is that filter's state**:
//! the 15-state plus `msckf_window` cloned poses `(δp_c, δθ_c)` every `msckf_every` frames,
//! and the pose step is its update with the multi-state constraints of the tracks of
//! immature landmarks (each track triangulated over the clones, the point removed by the
//! left null space, `χ²` gate), and, since the slam-6 session, the EKF-SLAM update of up to
//! `msckf_slam_features` long-lived points kept in that state with their cross-covariances
//! (the hybrid MSCKF/EKF-SLAM of the [`ekf::msckf`](crate::estimate::ekf::msckf) module docs,
//! "SLAM features"): a corner that comes back, re-identified by the shared map, corrects the
//! shared part and so every particle — the loop closure. `msckf_slam_features = 0` is the
//! odometry of before.
//!
//! *Which part is Rao-Blackwellised, and why.* Paper 000 §3 samples the whole 6-DoF pose per
//! particle (§3.2 eq. 1) and weighs it (§3.4); paper 001 §2.2.3 factorises SLAM so that what
//! is linear-Gaussian given the sampled part is handled analytically (FastSLAM: landmarks
//! given the trajectory). The pose step is done **once, on the shared Gaussian part**, not per
//! particle: the constraint of a track is linear in the error state around the mean to first
//! order (the geometry differs between particles by the roughening only, millimetres), so
//! every particle gets the same correction `Δx = K r₀` and the covariance is updated once,
//! `P ← P − K S Kᵀ` — the particles are offsets from the Gaussian part's nominal state, and
//! the filter is the mixture `Σᵢ wᵢ 𝒩(xᵢ, P)` (its reported pose covariance: see "The reported
//! covariance" below). A per-particle MSCKF (clones, triangulation and a
//! `(15 + 6W)`-dimensional covariance per particle) would cost `N` times the baseline for a
//! difference the linearisation does not resolve.
//!
//! *The per-particle landmarks* can weigh the particles (`weigh_mature`: built and updated by
//! every particle from its own poses, FastSLAM, and weighed as on the FastSLAM 2.0 path but
//! without its pose correction). They do not by default, and are then not maintained:
//! the weights then select among particles that differ only by their roughening random walk
//! (no per-particle correction pulls an offset back), resampling concentrates the mean on a
//! few of those walks, and the landmarks cannot tell the walks apart because each particle's
//! landmarks agree with its own drift — the same correlation of anchor and pose that the
//! MSCKF avoids. Tuning flights 1001–1010, 30 s, N = 64, position RMSE mean ± sd: weighing
//! 36.7 ± 15.5 cm (1.70°), weighing with a tenth of the velocity roughening 18.3 ± 7.2 cm,
//! weighing at temperature 10 86.2 ± 31.5 cm, **not weighing 10.5 ± 2.4 cm (0.64°)**, and
//! 10.2 ± 2.3 cm once the reported covariance includes the Gaussian part's (the shared map's
//! refinement uses it); the FastSLAM 2.0 step (`msckf = false`) 54.8 ± 36.8 cm; the
//! MSCKF-EKF alone 10.1 ± 2.4 cm. Without weights the particles add nothing to the Gaussian
//! part's estimate (no roughening either: 10.6 ± 2.1 cm): the evidence says that, on these
//! flights, the filter's accuracy is the MSCKF's. Weighing by the MSCKF residuals per
//! particle (offsets `eᵢ`, `r₀ − H₀ eᵢ`) on top of the shared correction would count the same
//! constraint twice, and in place of it would sample what the linear update computes exactly.
//!
//! # The reported covariance
//!
//! Weighed (`weigh_mature`), the particles are the components of the posterior mixture
//! `Σᵢ wᵢ 𝒩(xᵢ, P)`, and the filter reports its covariance: their spread plus `P`'s pose
//! block. Not weighed (the default), their offsets are roughening draws that no measurement
//! selects or corrects (every particle gets the same correction), so the spread is injected
//! noise rather than uncertainty of the estimate, and it grows without bound: a velocity walk
//! integrates into position. Reported as part of the covariance, it made the pose NEES about
//! 0.09 where 3 is consistent. It also reached the shared map, which refines its landmarks
//! with the reported pose covariance (`LandmarkMap::refine_uncertain`, called by the VIO
//! stage): with the spread in it the shared part took about 14 % more tracks as multi-state
//! features (seed 1001: 1 445 against 1 276 without it), more work per update for no
//! accuracy. The covariance is then `P`'s pose block alone. Tuning flights 1001–1010, 30 s
//! (`vio_eval --tuning --only 16,32,64,128`), position RMSE mean ± sd and mean NEES, mixture
//! covariance → `P`'s:
//! N = 16 6.97 ± 2.55 cm, 0.12 → 6.91 ± 2.22 cm, 1.89; N = 32 6.91 ± 2.66, 0.11 → 6.99 ±
//! 2.31, 1.96; N = 64 6.63 ± 2.38, 0.09 → 6.72 ± 2.05, 1.89; N = 128 6.50 ± 2.43, 0.08 →
//! 6.39 ± 1.92, 1.71: the same accuracy within the flights' spread, and a consistent
//! covariance. (With the roughening and the particles' bias random walks off, the particles
//! stay identical and the mixture's covariance is `P`'s: N = 64 6.51 ± 1.74 cm, NEES 1.76.)
//!
//! This path allocates nothing per update (the MSCKF's workspace and feature pool are sized
//! at construction), as the FastSLAM 2.0 path (`msckf = false`).
//!
//! # The FastSLAM 1.0 path (`pose_proposal = false`)
//!
//! The IMU proposal, then the predictive density of each landmark EKF as the likelihood,
//! `ν ~ 𝒩(0, S)`, `S = H Σ Hᵀ + σ² I`, evaluated before the landmark is updated. Two forms
//! ([`SlamLikelihood`]): `Kde` (default there) — paper 000 §3.4's mean of kernels over the
//! features, each kernel the anisotropic Gaussian `h_j² I + f² H Σ Hᵀ` (the §3.4 kernel
//! marginalised over the particle's landmark); `Gaussian` — the product with an outlier floor.
//! On the tuning flights both diverged (30 s, N = 64: 38 ± 24 m with the KDE, worse with the
//! product): the particles cannot find velocity and biases by sampling alone.
//!
//! # Storage
//!
//! `N × capacity` landmarks in a [`CowSlots`] pool: resampling copies rows of chunk indices,
//! a write copies a chunk only if another particle shares it; no allocation after construction.
//! Landmarks are keyed by the shared map's slot and serial ([`LandmarkSlot`]): the shared map
//! associates tracks with landmarks (and re-identifies revisited ones, which closes loops per
//! particle); each particle keeps its own estimate of every slot.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix6, SMatrix, SVector, Vector2, Vector3, Vector6};

use alloc::vec::Vec;

use crate::estimate::camera::PinholeCamera;
use crate::estimate::ekf::msckf::{Msckf, MsckfParams};
use crate::estimate::ekf::{EkfParams, Eskf};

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
    /// Tracker noise for the landmark filters, pixels. Default 1 (tuning flights, PF N = 64,
    /// 30 s: 271 ± 118 cm with 1 px, 826 ± 1124 cm with 0.75 px, at `weigh_relative_sigma`
    /// 0.03).
    pub pixel_sigma: f64,
    /// Depth prior of a new landmark, m. Default 3.
    pub initial_depth: f64,
    /// Standard deviation of the inverse-depth prior, 1/m. Default 0.5.
    pub inverse_depth_sigma: f64,
    /// Innovation gate of a landmark update (χ², 2 dof). Default 13.8 (99.9 %).
    pub gate_chi2: f64,
    /// Outlier probability `ε` of the Gaussian form. Default 0.02.
    pub outlier_probability: f64,
    /// A landmark is weighed (and used for the pose) once its `σ_ρ / ρ` is below this.
    /// Default 0.03, the shared map's maturity (tuning flights at 1 px: 271 ± 118 cm with 0.03,
    /// 359 ± 193 cm with 0.1; 1 was far worse: unconverged depths bias the attitude).
    pub weigh_relative_sigma: f64,
    /// The Gaussian form's log-likelihood is divided by this. Default 1.
    pub temperature: f64,
    /// Draw each particle's pose from its observation-conditioned posterior (FastSLAM 2.0
    /// proposal, see `ParticleFilter::weigh_slam2`) instead of the IMU prior. Default `true`.
    pub pose_proposal: bool,
    /// Standard deviation of a landmark's world position added to its prediction, m: the
    /// anchor pose's own error, which the landmark filter (conditioned on the particle's pose)
    /// does not carry once the particle's pose is corrected. Default 0.01 (as the shared map's
    /// `anchor_sigma`).
    pub anchor_sigma: f64,
    /// Roughening of the corrected particles (the FastSLAM 2.0 path's `Σ_move`: position
    /// m/√s, attitude rad/√s, velocity m/s/√s), in place of the filter's `sigma_*`, which are
    /// sized for localisation (where the absolute pose is observed and diffusion is corrected;
    /// in SLAM, diffusion in the unobserved directions is drift). Default 0.001, 0.01°, 0.01
    /// (tuning flights).
    pub roughen: [f64; 3],
    /// Weigh with the marginal over the shared pose covariance (`+ ½ ηᵀ (P_x⁻¹ + Λ)⁻¹ η −
    /// ½ ln det(I + P_x Λ)`); `false`: the predictive densities at the predicted pose only
    /// (the step prior of FastSLAM 2.0 is the IMU noise of one step, negligible here).
    /// Default `true`.
    pub marginal_weight: bool,
    /// Include the normaliser `−½ ln det 2π S_j` of each landmark's predictive density in the
    /// weight. Default `false`: a landmark is weighed only once its depth has converged, so the
    /// weights never see the early observations that carry its parallax evidence, and the
    /// normalisers of the later ones then favour the particles whose landmarks are more
    /// confident — those that overestimate the baseline, i.e. the scale (on a synthetic scene
    /// with exact IMU, 32 particles collapsed on a 10 %-scaled map with it, pose error 4 cm
    /// against 1 cm for one particle). Without it the weight is `−½ Σ ν_jᵀ S_j⁻¹ ν_j`:
    /// consistency only, which a wrong trajectory loses.
    pub normaliser: bool,
    /// Draw each particle's pose from the posterior `𝒩(μᵢ, (P_x⁻¹ + Λ̄)⁻¹)` (FastSLAM 2.0)
    /// rather than adding the `roughen` noise to the corrected mean. Default `false` (worse on
    /// the tuning flights).
    pub posterior_draw: bool,
    /// Keep the sampled initial cloud ([`InitialSpread`](super::InitialSpread)) in SLAM.
    /// Default `false`: on the FastSLAM 2.0 path the initial uncertainty is carried by the
    /// shared vehicle covariance, and the first SLAM update puts every particle at the mean.
    /// A sampled spread in the directions SLAM cannot observe (yaw; the gyro bias only weakly,
    /// through landmarks that absorb each particle's own drift) is never pulled back: each
    /// particle builds a map that agrees with its own drift, resampling on weights that cannot
    /// tell them apart picks survivors at random, and the mean inherits their drift (tuning
    /// flights 1001–1005, 30 s, N = 64: 163 cm / 22.4° sampled, 57 cm / 6.8° collapsed).
    pub sample_initial: bool,
    /// The shared Gaussian part is a multi-state constraint filter ([`Msckf`]): the shared
    /// vehicle covariance carries a window of cloned poses, the pose step uses the
    /// multi-state constraints of the tracks of immature landmarks (the point marginalised
    /// by the left null space), and the per-particle landmarks only weigh (see the
    /// [module docs](self), "Rao-Blackwellised pose step"). `false`: the FastSLAM 2.0 pose
    /// step on the converged per-particle landmarks with a 15 × 15 covariance. Both
    /// allocate nothing per update. Default `true`.
    pub msckf: bool,
    /// Clone slots of the shared MSCKF part. Default 30 (as the MSCKF baseline; tuning
    /// flights 1001–1010, N = 64, not weighing, slots × every: 20 × 3 11.8 ± 2.6 cm,
    /// 30 × 3 10.5 ± 2.4 cm; 20 × 5 11.4 ± 3.4 cm and 10 × 5 13.1 ± 3.4 cm at about half and
    /// a third of the cost — a legitimate trade for speed).
    pub msckf_window: usize,
    /// Clone every this many measurement frames. Default 3.
    pub msckf_every: usize,
    /// SLAM features in the shared MSCKF part's state
    /// ([`MsckfParams::slam_features`]; `0`: off, the odometry of before). Default as the
    /// MSCKF baseline's.
    pub msckf_slam_features: usize,
    /// See [`MsckfParams::slam_min_observations`]. Default as the MSCKF baseline's.
    pub msckf_slam_min_observations: usize,
    /// The shared MSCKF part's other parameters (pixel noise, gates, first estimates, …);
    /// its `window`, `clone_every`, `slam_features` and `slam_min_observations` are the four
    /// fields above. Default [`MsckfParams::default`], the MSCKF baseline's.
    pub msckf_base: MsckfParams,
    /// With `msckf`: weigh the particles with their converged landmarks (the FastSLAM part,
    /// the weight of the FastSLAM 2.0 path without its pose correction). Default `false`:
    /// no weighting; the particles differ by the roughening only. Tuning flights 1001–1010,
    /// N = 64: 36.7 ± 15.5 cm with it, 10.5 ± 2.4 cm without (see the [module docs](self)).
    pub weigh_mature: bool,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            per_particle: true,
            likelihood: SlamLikelihood::Kde,
            capacity: 1024,
            pixel_sigma: 1.0,
            initial_depth: 3.0,
            inverse_depth_sigma: 0.5,
            gate_chi2: 13.8,
            outlier_probability: 0.02,
            weigh_relative_sigma: 0.03,
            temperature: 1.0,
            pose_proposal: true,
            anchor_sigma: 0.01,
            posterior_draw: false,
            sample_initial: false,
            msckf: true,
            msckf_window: 30,
            msckf_every: 3,
            msckf_slam_features: MsckfParams::default().slam_features,
            msckf_slam_min_observations: MsckfParams::default().slam_min_observations,
            msckf_base: MsckfParams::default(),
            weigh_mature: false,
            marginal_weight: true,
            normaliser: false,
            roughen: [0.001, 0.01f64.to_radians(), 0.01],
        }
    }
}

impl SlamParams {
    /// The parameters of the shared MSCKF part: [`SlamParams::msckf_base`] with the window,
    /// clone rate and SLAM-feature fields of these parameters.
    pub fn shared_msckf(&self) -> MsckfParams {
        MsckfParams {
            window: self.msckf_window,
            clone_every: self.msckf_every,
            slam_features: self.msckf_slam_features,
            slam_min_observations: self.msckf_slam_min_observations,
            ..self.msckf_base
        }
    }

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
        let finite = |v: f64| v >= 0.0 && v.is_finite();
        if !(self.roughen.iter().all(|v| finite(*v)) && finite(self.anchor_sigma)) {
            return Err(ParamError::new(
                "pf",
                "slam.roughen",
                self.roughen[0],
                "≥ 0",
            ));
        }
        if self.msckf {
            self.shared_msckf().validate()?;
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
        self.predict_full(r_cw, p_wc).map(|(uv, jac, _)| (uv, jac))
    }

    /// As [`predict`](Self::predict), also returning the unnormalised camera-frame ray `h`
    /// (the point in the camera frame times `ρ`).
    #[inline]
    pub fn predict_full(
        &self,
        r_cw: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>, Vector3<f64>)> {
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
        Some((Vector2::new(u, v), jp * jx, h))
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
    lin: Vec<Linearised>,
    /// The shared vehicle covariance (its propagation; nominal state reset to the mean), when
    /// `SlamParams::msckf` is off.
    ekf: Eskf,
    /// The shared Gaussian part with clones, with `SlamParams::msckf`.
    msckf: Option<Msckf>,
}

/// One observation linearised at a particle's predicted pose.
#[derive(Clone, Copy, Debug)]
struct Linearised {
    nu: Vector2<f64>,
    s_inv: Matrix2<f64>,
    /// Inverse of the landmark filter's own innovation covariance (no anchor term).
    s_lm_inv: Matrix2<f64>,
    hm: Matrix2x3<f64>,
    hp: SMatrix<f64, 2, 6>,
    d2: f64,
    /// 0: unused, 1: inlier (weighed, in the pose step), 2: outlier (weighed by the floor),
    /// 3: update only (not yet weighed), 4: new landmark.
    kind: u8,
}

impl Linearised {
    fn zero() -> Self {
        Linearised {
            nu: Vector2::zeros(),
            s_inv: Matrix2::zeros(),
            s_lm_inv: Matrix2::zeros(),
            hm: Matrix2x3::zeros(),
            hp: SMatrix::<f64, 2, 6>::zeros(),
            d2: 0.0,
            kind: 0,
        }
    }
}

impl ParticleMaps {
    /// Maps for `particles` particles.
    pub fn new(
        particles: usize,
        params: &SlamParams,
        max_observations: usize,
        camera: PinholeCamera,
    ) -> Self {
        ParticleMaps {
            msckf: params.msckf.then(|| {
                Msckf::new(params.shared_msckf(), camera)
                    .expect("SlamParams::validate checks the MSCKF window")
            }),
            ekf: Eskf::new(
                EkfParams::default(),
                crate::estimate::camera::PinholeCamera::DVS240,
            )
            .expect("default EKF parameters are valid"),
            lin: alloc::vec![Linearised::zero(); max_observations],
            store: CowSlots::new(particles, params.capacity, ParticleLandmark::EMPTY),
            weighed: 0,
            gated: 0,
            d2_sum: 0.0,
        }
    }
}

impl ParticleMaps {
    /// The landmark estimates particle `particle` holds.
    pub fn landmarks(&self, particle: usize) -> impl Iterator<Item = &ParticleLandmark> + '_ {
        (0..self.store.slots())
            .map(move |k| self.store.get(particle, k))
            .filter(|l| l.valid)
    }

    /// Propagates the shared vehicle covariance with one IMU reading.
    pub fn vehicle_propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) {
        use crate::estimate::vio::VioFilter;
        match self.msckf.as_mut() {
            Some(m) => m.propagate(accel, gyro, dt),
            None => self.ekf.propagate(accel, gyro, dt),
        }
    }

    /// Restarts the shared vehicle covariance at `state`.
    pub fn vehicle_reset(&mut self, state: &crate::estimate::imu::NavState) {
        use crate::estimate::vio::VioFilter;
        self.ekf.reset(state);
        if let Some(m) = self.msckf.as_mut() {
            m.reset(state);
        }
    }

    /// The shared MSCKF part, with `SlamParams::msckf`.
    pub fn msckf(&self) -> Option<&Msckf> {
        self.msckf.as_ref()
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
            let (np, na) =
                super::move_noise(&self.params, &mut self.rng, &mut self.particles[i], dt);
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
                let terms = &mut self.terms[..used];
                if kde_mode {
                    ll = super::log_sum_exp::log_mean_exp(terms);
                } else {
                    for &t in terms.iter() {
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

impl ParticleFilter {
    /// The measurement step with per-particle landmarks, FastSLAM 2.0 path.
    ///
    /// For particle `i` at its IMU-predicted state, every observation of one of its converged
    /// landmarks is linearised in the pose error `δ = (δp, δθ)` (world position, body-frame
    /// attitude): `ν_j ≈ H_j δ + e_j`, `e_j ~ 𝒩(0, S_j)`, `S_j = H_m Σ_m H_mᵀ + σ² I + σ_a² ρ² J Jᵀ`
    /// (the landmark marginalised as in FastSLAM 2.0, plus the anchor term). With
    /// `Λᵢ = Σ H_jᵀ S_j⁻¹ H_j`, `ηᵢ = Σ H_jᵀ S_j⁻¹ ν_j` and the shared vehicle covariance `P`
    /// (pose block `P_x`), the particle's 15-state moves by the Kalman correction
    /// `Δx = P Hᵀ (Λ̄ P_x + I)⁻¹ ηᵢ` (`Λ̄` the first particle's information: the geometry is
    /// the same for all), then `roughen` noise is added (or, with `posterior_draw`, the pose is
    /// drawn from `𝒩(·, (P_x⁻¹ + Λ̄)⁻¹)`). Weight: `ln w += Σ_inliers (ln(1 − ε) − d²_j / 2)
    /// + Σ_outliers ln(ε / A)` (`d²_j = ν_jᵀ S_j⁻¹ ν_j`, gate `gate_chi2`), with the marginal
    /// over `P_x`, `+ ½ ηᵀ (P_x⁻¹ + Λ)⁻¹ η − ½ ln det(I + P_x Λ)` (`marginal_weight`), and
    /// `−½ ln det 2π S_j` only with `normaliser`. Then every landmark is updated from the
    /// corrected pose (linearisation reused, `ν ← ν − H δ`), new ones are initialised from it,
    /// and `P ← P − G Λ̄ H P`.
    pub(super) fn weigh_slam2(&mut self, obs: &[MatchedObservation], dt: f64) {
        let m = obs.len().min(self.params.max_observations);
        let obs = &obs[..m];
        let focal = self.camera.focal();
        let sp = self.params.slam;
        let sn2 = (sp.pixel_sigma / focal) * (sp.pixel_sigma / focal);
        let f2 = focal * focal;
        self.stats.updates += 1;
        self.stats.last_lambda = 1.0;
        self.stats.lambda_sum += 1.0;
        let area = f64::from(self.camera.width) * f64::from(self.camera.height);
        let ln_out = libm::log(sp.outlier_probability / area);
        let ln_in = libm::log(1.0 - sp.outlier_probability);
        let ln_2pi = libm::log(core::f64::consts::TAU);
        let s = libm::sqrt(dt.max(0.0));
        let p = &self.params;
        let (sv, sbg, sba) = (
            sp.roughen[2] * s,
            p.sigma_gyro_bias * s,
            p.sigma_accel_bias * s,
        );
        let (spos, satt) = (sp.roughen[0] * s, sp.roughen[1] * s);
        let Some(maps) = self.maps.as_mut() else {
            return;
        };
        // Rao-Blackwellised pose step: the shared Gaussian part (the MSCKF on the mean, its
        // clones in the shared covariance) corrects the mean with the multi-state
        // constraints; every particle is moved by the same correction (the particles are
        // offsets from the Gaussian part's nominal state).
        let with_msckf = maps.msckf.is_some();
        let big_p = if let Some(ms) = maps.msckf.as_mut() {
            use crate::estimate::vio::VioFilter;
            let before = ms.nominal();
            ms.update(obs, dt);
            let after = ms.nominal();
            let dp = after.p - before.p;
            let dv = after.v - before.v;
            let dq = before.q.inverse() * after.q;
            let (dbg, dba) = (after.bg - before.bg, after.ba - before.ba);
            for x in &mut self.particles {
                x.p += dp;
                x.v += dv;
                x.q *= dq;
                x.bg += dbg;
                x.ba += dba;
            }
            ms.covariance().fixed_view::<15, 15>(0, 0).into_owned()
        } else {
            *maps.ekf.covariance_mut()
        };
        if with_msckf && !sp.weigh_mature {
            // Landmarks that weigh nothing and correct nothing are not maintained: the
            // particles get the roughening only (the same draws as the loop below).
            for x in &mut self.particles {
                let z: [f64; 15] = super::normals(&mut self.rng);
                x.p += Vector3::new(z[9], z[10], z[11]) * spos;
                x.q = super::perturb(&x.q, &(Vector3::new(z[12], z[13], z[14]) * satt));
                x.v += Vector3::new(z[0], z[1], z[2]) * sv;
                x.bg += Vector3::new(z[3], z[4], z[5]) * sbg;
                x.ba += Vector3::new(z[6], z[7], z[8]) * sba;
            }
            self.normalise();
            self.resample_if_needed();
            self.recompute_estimate();
            if let Some(ms) = self.maps.as_mut().and_then(|m| m.msckf.as_mut()) {
                ms.set_nominal(&self.mean);
            }
            return;
        }
        // The shared vehicle covariance and its pose block `P_x = H P Hᵀ` (H picks δp, δθ).
        let mut ph = SMatrix::<f64, 15, 6>::zeros();
        ph.fixed_view_mut::<15, 3>(0, 0)
            .copy_from(&big_p.fixed_view::<15, 3>(0, 0));
        ph.fixed_view_mut::<15, 3>(0, 3)
            .copy_from(&big_p.fixed_view::<15, 3>(0, 6));
        let mut pp = Matrix6::zeros();
        pp.fixed_view_mut::<6, 3>(0, 0)
            .copy_from(&ph.fixed_view::<3, 6>(0, 0).transpose());
        pp.fixed_view_mut::<6, 3>(0, 3)
            .copy_from(&ph.fixed_view::<3, 6>(6, 0).transpose());
        let pp = (pp + pp.transpose()) * 0.5;
        let pp_inv = pp.try_inverse().unwrap_or_else(Matrix6::zeros);
        let log_det_pp = pp.determinant().max(1e-300);
        let log_det_pp = libm::log(log_det_pp);
        let mut gain: Option<(SMatrix<f64, 15, 6>, Matrix6<f64>)> = None;
        let mut post_l: Option<Matrix6<f64>> = None;
        for i in 0..self.particles.len() {
            let z: [f64; 15] = super::normals(&mut self.rng);
            let r_wb = self.particles[i].q.to_rotation_matrix().into_inner();
            let r_bw = r_wb.transpose();
            let p_i = self.particles[i].p;
            // Pass 1: linearise at the predicted pose.
            let mut lam = Matrix6::zeros();
            let mut eta = Vector6::zeros();
            let mut ll = 0.0;
            let mut any = false;
            for (o, lin) in obs.iter().zip(maps.lin.iter_mut()) {
                lin.kind = 0;
                let Some(slot) = o.slot else { continue };
                let idx = slot.index as usize;
                if idx >= maps.store.slots() {
                    continue;
                }
                let lm = maps.store.get(i, idx);
                if !lm.valid || lm.serial != slot.serial {
                    lin.kind = 4;
                    continue;
                }
                let r_cw = o.rel_r.tr_mul(&r_bw);
                let p_c = p_i + r_wb * o.rel_p;
                let Some((pred, hm, h)) = lm.predict_full(&r_cw, &p_c) else {
                    continue;
                };
                let nu = Vector2::new(o.uv.0 - pred.x, o.uv.1 - pred.y);
                // Anchor uncertainty: σ_a² ρ² J Jᵀ (J the projection Jacobian of the ray `h`).
                let iz = 1.0 / h.z;
                let jp = Matrix2x3::new(iz, 0.0, -h.x * iz * iz, 0.0, iz, -h.y * iz * iz);
                let sa2 = sp.anchor_sigma * sp.anchor_sigma * lm.x.z * lm.x.z;
                let s_lm = hm * lm.cov * hm.transpose() + Matrix2::identity() * sn2;
                let s_mat = s_lm + jp * jp.transpose() * sa2;
                let (Some(s_inv), Some(s_lm_inv)) = (s_mat.try_inverse(), s_lm.try_inverse())
                else {
                    continue;
                };
                let d2 = (nu.transpose() * s_inv * nu)[0];
                let hp = pose_jacobian(&h, lm.x.z, &o.rel_r, &r_bw);
                let weigh = lm.relative_sigma() < sp.weigh_relative_sigma;
                lin.nu = nu;
                lin.s_inv = s_inv;
                lin.s_lm_inv = s_lm_inv;
                lin.hm = hm;
                lin.hp = hp;
                lin.d2 = d2;
                lin.kind = if !weigh {
                    3
                } else if d2 <= sp.gate_chi2 {
                    1
                } else {
                    2
                };
                match lin.kind {
                    1 => {
                        let hs = hp.transpose() * s_inv;
                        lam += hs * hp;
                        eta += hs * nu;
                        ll += ln_in - 0.5 * d2;
                        if sp.normaliser {
                            let det = s_mat.determinant() * f2 * f2;
                            ll -= ln_2pi + 0.5 * libm::log(det.max(1e-300));
                        }
                        maps.d2_sum += d2;
                        maps.weighed += 1;
                        any = true;
                    }
                    2 => {
                        ll += ln_out;
                        maps.weighed += 1;
                    }
                    _ => {}
                }
            }
            // The correction: the Kalman update of the particle's 15-state with the pose
            // information of its own landmarks, `Δx = P Hᵀ (Λ̄ P_x + I)⁻¹ η`, the gain from
            // the first particle's information `Λ̄` (the geometry is the same for all).
            let mut dx = SVector::<f64, 15>::zeros();
            if any && with_msckf {
                // The landmarks weigh only (their pose information would count the tracks
                // the MSCKF already used a second time, and their anchor errors are
                // correlated with the poses): the marginal over `P_x`, no correction.
                if sp.marginal_weight
                    && let Some(ch) = nalgebra::Cholesky::new(pp_inv + lam)
                {
                    let mu = ch.solve(&eta);
                    let l = ch.l();
                    let log_det_info: f64 = (0..6).map(|k| 2.0 * libm::log(l[(k, k)])).sum();
                    ll += 0.5 * eta.dot(&mu) - 0.5 * (log_det_info + log_det_pp);
                }
            } else if any {
                if gain.is_none() {
                    let g = (lam * pp + Matrix6::identity())
                        .try_inverse()
                        .map(|inv| ph * inv);
                    gain = g.map(|g| (g, lam));
                    if sp.posterior_draw {
                        post_l = nalgebra::Cholesky::new(pp_inv + lam)
                            .and_then(|c| c.inverse().cholesky())
                            .map(|c| c.l());
                    }
                }
                if let Some((g, _)) = &gain {
                    dx = g * eta;
                }
                // Marginal likelihood under the pose prior 𝒩(x̂ᵢ, P_x):
                // + ½ ηᵀ (P_x⁻¹ + Λ)⁻¹ η − ½ ln det(I + P_x Λ).
                if !sp.marginal_weight {
                } else if let Some(ch) = nalgebra::Cholesky::new(pp_inv + lam) {
                    let mu = ch.solve(&eta);
                    let l = ch.l();
                    let log_det_info: f64 = (0..6).map(|k| 2.0 * libm::log(l[(k, k)])).sum();
                    ll += 0.5 * eta.dot(&mu) - 0.5 * (log_det_info + log_det_pp);
                }
            }
            let x = &mut self.particles[i];
            let (dp, dth) = match (&post_l, any) {
                (Some(l), true) => {
                    let d = l * Vector6::new(z[9], z[10], z[11], z[12], z[13], z[14]);
                    (
                        Vector3::new(dx[0] + d[0], dx[1] + d[1], dx[2] + d[2]),
                        Vector3::new(dx[6] + d[3], dx[7] + d[4], dx[8] + d[5]),
                    )
                }
                _ => (
                    Vector3::new(dx[0], dx[1], dx[2]) + Vector3::new(z[9], z[10], z[11]) * spos,
                    Vector3::new(dx[6], dx[7], dx[8]) + Vector3::new(z[12], z[13], z[14]) * satt,
                ),
            };
            x.p += dp;
            x.q = super::perturb(&x.q, &dth);
            x.v += Vector3::new(dx[3], dx[4], dx[5]) + Vector3::new(z[0], z[1], z[2]) * sv;
            x.bg += Vector3::new(dx[9], dx[10], dx[11]) + Vector3::new(z[3], z[4], z[5]) * sbg;
            x.ba += Vector3::new(dx[12], dx[13], dx[14]) + Vector3::new(z[6], z[7], z[8]) * sba;
            let delta = Vector6::new(dp.x, dp.y, dp.z, dth.x, dth.y, dth.z);
            let r_wb = x.q.to_rotation_matrix().into_inner();
            let r_bw = r_wb.transpose();
            let p_i = x.p;
            // Pass 2: the landmarks from the corrected pose (linearisation reused).
            for (o, lin) in obs.iter().zip(maps.lin.iter()) {
                let Some(slot) = o.slot else { continue };
                match lin.kind {
                    4 => {
                        let r_cw = o.rel_r.tr_mul(&r_bw);
                        let p_c = p_i + r_wb * o.rel_p;
                        *maps.store.get_mut(i, slot.index as usize) = ParticleLandmark::new(
                            slot.serial,
                            o.uv,
                            &r_cw.transpose(),
                            &p_c,
                            &sp,
                            focal,
                        );
                    }
                    1 | 3 if lin.d2 <= sp.gate_chi2 => {
                        let nu = lin.nu - lin.hp * delta;
                        // The landmark filter is conditioned on the particle's poses, the
                        // anchor's included: the anchor term (a constant offset of this
                        // landmark, not per-observation noise) belongs to the pose step and
                        // the weight only. In the landmark's gain it slowed and biased its
                        // convergence (noise-free synthetic flight, exact poses, 1.5 s:
                        // median landmark error 7 mm with it, 0.9 mm without).
                        maps.store.get_mut(i, slot.index as usize).correct(
                            &nu,
                            &lin.hm,
                            &lin.s_lm_inv,
                            sn2,
                        );
                    }
                    1..=3 => maps.gated += 1,
                    _ => {}
                }
            }
            self.log_w[i] += ll / sp.temperature;
        }
        // The shared covariance after the update: P ← P − G Λ̄ H P.
        if let Some((g, lam)) = gain {
            let cov = maps.ekf.covariance_mut();
            *cov -= g * lam * ph.transpose();
            *cov = (*cov + cov.transpose()) * 0.5;
        }
        self.normalise();
        self.resample_if_needed();
        self.recompute_estimate();
        if let Some(maps) = self.maps.as_mut() {
            maps.ekf.set_nominal(&self.mean);
            if let Some(ms) = maps.msckf.as_mut() {
                ms.set_nominal(&self.mean);
            }
        }
    }
}

/// The Jacobian of the normalised prediction in the update-time pose error `(δp, δθ)` (world
/// position, body-frame attitude `R Exp(δθ)`), for the unnormalised ray `h`, inverse depth
/// `rho`, intra-frame rotation `rel_r` and world → body rotation `r_bw`: `∂h/∂p = −ρ ΔRᵀ Rᵀ`,
/// `∂h/∂θ = ΔRᵀ [ΔR h]×` (the intra-frame offset's own rotation, millimetres, neglected).
#[inline]
fn pose_jacobian(
    h: &Vector3<f64>,
    rho: f64,
    rel_r: &Matrix3<f64>,
    r_bw: &Matrix3<f64>,
) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / h.z;
    let jp = Matrix2x3::new(iz, 0.0, -h.x * iz * iz, 0.0, iz, -h.y * iz * iz);
    let dh_dp = -(rel_r.tr_mul(r_bw)) * rho;
    let dh_dt = rel_r.tr_mul(&(rel_r * h).cross_matrix());
    let mut hp = SMatrix::<f64, 2, 6>::zeros();
    hp.fixed_view_mut::<2, 3>(0, 0).copy_from(&(jp * dh_dp));
    hp.fixed_view_mut::<2, 3>(0, 3).copy_from(&(jp * dh_dt));
    hp
}

/// `ln 𝒩(ν; 0, S)` for a normalised-coordinate residual, expressed in pixels (`f² S`).
#[inline]
fn log_density(nu: &Vector2<f64>, s: &Matrix2<f64>, f2: f64, ln_2pi: f64) -> Option<f64> {
    let det = s.determinant();
    if det.is_nan() || det <= 0.0 {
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
    fn the_pose_jacobian_matches_finite_differences() {
        let params = SlamParams::default();
        let (r0, p0) = look(Vector3::new(0.0, 0.0, 1.0));
        let mut lm = ParticleLandmark::new(0, (0.1, -0.2), &r0, &p0, &params, 200.0);
        lm.x.z = 0.3;
        let q = nalgebra::UnitQuaternion::from_euler_angles(-1.4, 0.2, 0.5);
        let p = Vector3::new(0.3, -0.2, 1.1);
        let rel_r = nalgebra::Rotation3::new(Vector3::new(0.01, -0.02, 0.005)).into_inner();
        let rel_p = Vector3::new(0.004, 0.001, -0.002);
        let uv = |q: &nalgebra::UnitQuaternion<f64>, p: &Vector3<f64>| {
            let r = q.to_rotation_matrix().into_inner();
            let r_cw = rel_r.tr_mul(&r.transpose());
            lm.predict_full(&r_cw, &(p + r * rel_p)).unwrap()
        };
        let (u0, _, h) = uv(&q, &p);
        let r_bw = q.to_rotation_matrix().into_inner().transpose();
        let hp = pose_jacobian(&h, lm.x.z, &rel_r, &r_bw);
        let e = 1e-6;
        for k in 0..6 {
            let mut d = Vector3::zeros();
            d[k % 3] = e;
            let (u1, _, _) = if k < 3 {
                uv(&q, &(p + d))
            } else {
                uv(&(q * nalgebra::UnitQuaternion::from_scaled_axis(d)), &p)
            };
            let fd = (u1 - u0) / e;
            // The attitude column neglects the intra-frame offset's rotation (millimetres).
            let tol = if k < 3 { 1e-5 } else { 2e-3 };
            assert!(
                (fd - hp.column(k)).norm() < tol,
                "column {k}: {fd:?} vs {:?}",
                hp.column(k)
            );
        }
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
        assert!((lm.world() - x).norm() < 1e-3, "{:?}", lm.world());
        assert!(lm.relative_sigma() < 0.05, "{}", lm.relative_sigma());
        // The prediction from a new viewpoint is the projection of the estimated point.
        let (r, p) = look(Vector3::new(-0.5, 1.0, 1.3));
        let (pred, _) = lm.predict(&r.transpose(), &p).unwrap();
        let c = r.transpose() * (lm.world() - p);
        assert!((pred.x - c.x / c.z).abs() < 1e-12 && (pred.y - c.y / c.z).abs() < 1e-12);
        let (u, v) = obs(&r, &p);
        assert!((pred.x - u).abs() < 1e-3 && (pred.y - v).abs() < 1e-3);
    }
}
