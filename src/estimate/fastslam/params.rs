//! Configuration of [`FastSlam`](super::FastSlam): which member of the family, the robot's
//! models and noise, resampling.

use core::f64::consts::PI;

use nalgebra::Matrix2;

use super::hinf::HInfParams;
use super::model::MotionModel;
use super::pso::PsoParams;
use crate::params::ParamError;

/// How a particle's new pose is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Proposal {
    /// FastSLAM 1.0: from the motion model, `s_t ~ p(s_t | s_{t−1}, u_t)` (noise added to the
    /// control at every control step); weight `p(z_t | s_t, m)`.
    MotionModel,
    /// FastSLAM 2.0: from the motion model conditioned on the step's observations of mapped
    /// landmarks, `s_t ~ p(s_t | s_{t−1}, u_t, z_t, m)` (Gaussian, linearised); weight
    /// `p(z_t | s_{t−1}, u_t, m)`.
    Observation,
}

/// The per-particle landmark filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LandmarkUpdate {
    /// Extended Kalman filter (FastSLAM 1.0 and 2.0).
    Ekf,
    /// H∞ filter (paper 003, §2.1 and Eqs. 22–27); see [`super::hinf`].
    HInf(HInfParams),
}

/// The four members of the family measured in this crate; each is a preset of
/// [`FastSlamParams`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// FastSLAM 1.0 with EKF landmarks (`fs1`).
    FastSlam1,
    /// FastSLAM 2.0 with EKF landmarks (`fs2`).
    FastSlam2,
    /// FastSLAM 2.0 with H∞ landmarks (`hinf`; paper 003's Ref. [12]).
    HInfFastSlam2,
    /// FastSLAM 2.0 with H∞ landmarks and PSO/GA sampling (`pso-hinf`; paper 003's proposal).
    PsoHInfFastSlam2,
}

impl Algorithm {
    /// All four, in the order above.
    pub const ALL: [Algorithm; 4] = [
        Algorithm::FastSlam1,
        Algorithm::FastSlam2,
        Algorithm::HInfFastSlam2,
        Algorithm::PsoHInfFastSlam2,
    ];

    /// The short name the CLI uses: `fs1`, `fs2`, `hinf`, `pso-hinf`.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::FastSlam1 => "fs1",
            Algorithm::FastSlam2 => "fs2",
            Algorithm::HInfFastSlam2 => "hinf",
            Algorithm::PsoHInfFastSlam2 => "pso-hinf",
        }
    }

    /// The algorithm with the given short name.
    pub fn from_name(name: &str) -> Option<Algorithm> {
        Algorithm::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// Everything [`FastSlam`](super::FastSlam) needs to know.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastSlamParams {
    /// Number of particles (≥ 1).
    pub particles: usize,
    /// How poses are drawn.
    pub proposal: Proposal,
    /// The landmark filter.
    pub landmark_update: LandmarkUpdate,
    /// PSO/GA sampling after the proposal (paper 003 §4.1); only with
    /// [`Proposal::Observation`].
    pub pso: Option<PsoParams>,
    /// The robot's motion model.
    pub motion: MotionModel,
    /// Covariance of the control noise (2×2, in the control's units).
    pub control_cov: Matrix2<f64>,
    /// Covariance of a range–bearing measurement (`[m², m·rad; m·rad, rad²]`).
    pub obs_cov: Matrix2<f64>,
    /// Resample when `N_eff < resample_threshold · N` (in `(0, 1]`; 1 resamples after every
    /// update with observations).
    pub resample_threshold: f64,
}

fn diag(a: f64, b: f64) -> Matrix2<f64> {
    Matrix2::new(a * a, 0.0, 0.0, b * b)
}

impl FastSlamParams {
    /// `algorithm` with `particles`, the robot `motion` model and its noise covariances.
    pub fn new(
        algorithm: Algorithm,
        particles: usize,
        motion: MotionModel,
        control_cov: Matrix2<f64>,
        obs_cov: Matrix2<f64>,
    ) -> Self {
        let (proposal, landmark_update, pso) = match algorithm {
            Algorithm::FastSlam1 => (Proposal::MotionModel, LandmarkUpdate::Ekf, None),
            Algorithm::FastSlam2 => (Proposal::Observation, LandmarkUpdate::Ekf, None),
            Algorithm::HInfFastSlam2 => (
                Proposal::Observation,
                LandmarkUpdate::HInf(HInfParams::default()),
                None,
            ),
            Algorithm::PsoHInfFastSlam2 => (
                Proposal::Observation,
                LandmarkUpdate::HInf(HInfParams::default()),
                Some(PsoParams::default()),
            ),
        };
        FastSlamParams {
            particles,
            proposal,
            landmark_update,
            pso,
            motion,
            control_cov,
            obs_cov,
            resample_threshold: 0.5,
        }
    }

    /// Paper 003's §5.1 robot: car-like with a 0.8 m wheelbase, control noise σ_v = 0.05 m/s,
    /// σ_γ = 2° (steering), range–bearing noise σ_r = 0.08 m, σ_θ = 4°.
    pub fn paper003(algorithm: Algorithm, particles: usize) -> Self {
        FastSlamParams::new(
            algorithm,
            particles,
            MotionModel::Bicycle { wheelbase: 0.8 },
            diag(0.05, 2.0 * PI / 180.0),
            diag(0.08, 4.0 * PI / 180.0),
        )
    }

    /// The parameters' problems, if any.
    pub fn validate(&self) -> Result<(), ParamError> {
        let err = |param, value: &dyn core::fmt::Display, expected| {
            Err(ParamError::new("fastslam", param, value, expected))
        };
        if self.particles == 0 {
            return err("particles", &0, ">= 1");
        }
        if let Err(why) = self.motion.check() {
            return err("motion", &"bicycle", why);
        }
        for (name, m) in [("control_cov", self.control_cov), ("obs_cov", self.obs_cov)] {
            let sym = (m[(0, 1)] - m[(1, 0)]).abs() <= 1e-12 * (m[(0, 0)].abs() + m[(1, 1)].abs());
            if !sym || super::linalg::chol2(&m).is_none() {
                return err(name, &m, "symmetric positive definite");
            }
        }
        if !(self.resample_threshold > 0.0 && self.resample_threshold <= 1.0) {
            return err("resample_threshold", &self.resample_threshold, "in (0, 1]");
        }
        if let LandmarkUpdate::HInf(h) = self.landmark_update {
            if !(h.gamma > 0.0 && h.gamma.is_finite()) {
                return err("hinf.gamma", &h.gamma, "> 0 and finite");
            }
            if !(h.margin >= 0.0 && h.margin < 1.0) {
                return err("hinf.margin", &h.margin, "in [0, 1)");
            }
            let w = h.weighting;
            let psd = w[(0, 0)] >= 0.0 && w[(1, 1)] >= 0.0 && w.determinant() >= 0.0;
            if !psd || (w[(0, 1)] - w[(1, 0)]).abs() > 1e-12 || !w.iter().all(|v| v.is_finite()) {
                return err("hinf.weighting", &w, "symmetric positive semi-definite");
            }
        }
        if let Some(p) = &self.pso {
            if self.proposal != Proposal::Observation {
                return err("pso", &"set", "only with the FastSLAM 2.0 proposal");
            }
            if let Err((param, value, expected)) = p.check() {
                return err(param, &value, expected);
            }
        }
        Ok(())
    }
}

impl Default for FastSlamParams {
    /// Paper 003's proposed algorithm (PSO & H∞ FastSLAM 2.0) with its robot
    /// ([`paper003`](Self::paper003)) and 10 particles (its Fig. 3a).
    fn default() -> Self {
        FastSlamParams::paper003(Algorithm::PsoHInfFastSlam2, 10)
    }
}
