//! The baseline: an error-state extended Kalman filter (ESKF) on the same IMU samples and the
//! same matched observations as the particle filter (paper 000 §4.1 compares against an
//! EKF-VIO; paper 001 §2.2.3 gives the Kalman background, eqs. 2.4–2.5).
//!
//! Nominal state: [`NavState`]. Error state (15): `δp, δv, δθ, δb_g, δb_a` with
//! `R = R̂ Exp(δθ)` (body-frame rotation error). Continuous error dynamics (Solà 2017, §5.3.3):
//!
//! ```text
//! δṗ = δv
//! δv̇ = −R̂ [f − b̂_a]× δθ − R̂ δb_a − R̂ n_a
//! δθ̇ = −[ω − b̂_g]× δθ − δb_g − n_g
//! δḃ_g = n_bg,  δḃ_a = n_ba
//! ```
//!
//! discretised per IMU step as `F = I + A dt`, `Q_d = diag(σ²) dt` (white-noise densities from
//! the IMU's per-sample standard deviations, `σ_density = σ_sample · √dt_sample`).
//!
//! Measurement: each matched observation `j` is the pinhole projection of its landmark from the
//! pose at the observation's time (`R̂ ΔR_j`, `p̂ + R̂ Δp_j`), with noise
//! `R_j = σ_px² I + J_w Σ_w J_wᵀ` (tracker noise plus the landmark's own uncertainty). Updates
//! are sequential per observation (2×2 innovations), each gated by its Mahalanobis distance
//! (χ²₂ 99 % = 9.21) so that outlier tracks do not pull the estimate — the usual practice in
//! EKF-VIO; the residual of each later observation is taken against the accumulated correction.
//! The correction is injected into the nominal state once per frame, and `P` is kept symmetric.
//!
//! [`msckf`] is this filter with cloned poses in its state, for the bearings of landmarks that
//! are not mature yet.

mod dense;
pub mod msckf;

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix6, SMatrix, SVector, Vector2, Vector3};

use super::camera::PinholeCamera;
use super::imu::{NavState, gravity_world};
use super::vio::{MatchedObservation, VioFilter, VioParams, VioStage};
use crate::event::Timestamp;
use crate::params::ParamError;

type M15 = SMatrix<f64, 15, 15>;
type V15 = SVector<f64, 15>;

/// Parameters of the [`Eskf`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EkfParams {
    /// Accelerometer noise density, m/s²/√Hz. Default 0.01 g per sample at 200 Hz:
    /// 0.0981 / √200.
    pub accel_noise: f64,
    /// Gyro noise density, rad/s/√Hz. Default 0.1 °/s per sample at 200 Hz.
    pub gyro_noise: f64,
    /// Accelerometer-bias random walk, m/s²/√s. Default 2·10⁻³.
    pub accel_bias_walk: f64,
    /// Gyro-bias random walk, rad/s/√s. Default 2·10⁻⁴.
    pub gyro_bias_walk: f64,
    /// Tracker noise, pixels. Default 1.
    pub pixel_sigma: f64,
    /// Gate on each observation's squared Mahalanobis distance. Default 9.21 (χ²₂, 99 %).
    pub gate_chi2: f64,
    /// Initial standard deviations: position (m), velocity (m/s), attitude (rad), gyro bias
    /// (rad/s), accel bias (m/s²). Default as the particle filter's initial spread.
    pub initial_sigma: [f64; 5],
}

impl Default for EkfParams {
    fn default() -> Self {
        let rate = 200.0f64;
        EkfParams {
            accel_noise: 0.01 * super::imu::GRAVITY / libm::sqrt(rate),
            gyro_noise: 0.1f64.to_radians() / libm::sqrt(rate),
            accel_bias_walk: 2e-3,
            gyro_bias_walk: 2e-4,
            pixel_sigma: 1.0,
            gate_chi2: 9.21,
            initial_sigma: [0.005, 0.02, 0.2f64.to_radians(), 0.005, 0.05],
        }
    }
}

impl EkfParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("accel_noise", self.accel_noise),
            ("gyro_noise", self.gyro_noise),
            ("accel_bias_walk", self.accel_bias_walk),
            ("gyro_bias_walk", self.gyro_bias_walk),
            ("pixel_sigma", self.pixel_sigma),
            ("gate_chi2", self.gate_chi2),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new("ekf", name, v, "> 0"));
            }
        }
        if !self
            .initial_sigma
            .iter()
            .all(|s| *s >= 0.0 && s.is_finite())
        {
            return Err(ParamError::new(
                "ekf",
                "initial_sigma",
                self.initial_sigma[0],
                "≥ 0",
            ));
        }
        Ok(())
    }
}

/// Counts of the EKF's updates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EkfStats {
    /// Observations applied.
    pub applied: u64,
    /// Observations rejected by the gate.
    pub gated: u64,
}

/// The error-state EKF; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct Eskf {
    params: EkfParams,
    camera: PinholeCamera,
    g_w: Vector3<f64>,
    x: NavState,
    p: M15,
    stats: EkfStats,
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    v.cross_matrix()
}

/// The error-state transition `Φ ≈ I + F·dt` of the 15-dimensional error state
/// `δp, δv, δθ, δb_g, δb_a` over one IMU step at the nominal state `x` (paper 001 §2.2.3,
/// eq. 2.4): `δṗ = δv`, `δv̇ = −R[f]ₓδθ − Rδb_a`, `δθ̇ = −[ω]ₓδθ − δb_g`, with `f`, `ω` the
/// bias-corrected specific force and rate. Shared by the [`Eskf`] and the MSCKF (whose clones
/// are constant).
pub(super) fn error_transition(
    x: &NavState,
    accel: &Vector3<f64>,
    gyro: &Vector3<f64>,
    dt: f64,
) -> M15 {
    let r = x.q.to_rotation_matrix().into_inner();
    let f = accel - x.ba;
    let w = gyro - x.bg;
    let mut a = M15::identity();
    let i3 = Matrix3::identity() * dt;
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&i3);
    a.fixed_view_mut::<3, 3>(3, 6)
        .copy_from(&(-(r * skew(&f)) * dt));
    a.fixed_view_mut::<3, 3>(3, 12).copy_from(&(-r * dt));
    a.fixed_view_mut::<3, 3>(6, 6)
        .copy_from(&(Matrix3::identity() - skew(&w) * dt));
    a.fixed_view_mut::<3, 3>(6, 9).copy_from(&(-i3));
    a
}

/// Adds the IMU's process noise over `dt` to the 15-block `p` (white accelerometer and gyro
/// noise on `δv`, `δθ`; random walks of the biases), as both EKFs do.
pub(super) fn add_imu_noise(p: &mut M15, params: &EkfParams, dt: f64) {
    for (o, s) in [
        (3, params.accel_noise),
        (6, params.gyro_noise),
        (9, params.gyro_bias_walk),
        (12, params.accel_bias_walk),
    ] {
        for k in 0..3 {
            p[(o + k, o + k)] += s * s * dt;
        }
    }
}

impl Eskf {
    /// A filter for observations from `camera`; fails if `params` are out of range.
    pub fn new(params: EkfParams, camera: PinholeCamera) -> Result<Self, ParamError> {
        params.validate()?;
        let mut f = Eskf {
            params,
            camera,
            g_w: gravity_world(),
            x: NavState::default(),
            p: M15::zeros(),
            stats: EkfStats::default(),
        };
        f.reset(&NavState::default());
        Ok(f)
    }

    /// The full 15 × 15 error covariance.
    pub fn covariance(&self) -> &M15 {
        &self.p
    }

    /// The full 15 × 15 error covariance, for a filter that applies its own corrections (the
    /// particle filter's shared vehicle covariance, [`pf::slam`](crate::estimate::pf::slam)).
    pub fn covariance_mut(&mut self) -> &mut SMatrix<f64, 15, 15> {
        &mut self.p
    }

    /// Replaces the nominal state (the covariance is kept).
    pub fn set_nominal(&mut self, x: &NavState) {
        self.x = *x;
    }

    /// Update counts.
    pub fn stats(&self) -> EkfStats {
        self.stats
    }
}

impl VioFilter for Eskf {
    fn reset(&mut self, state: &NavState) {
        self.x = *state;
        self.p = M15::zeros();
        for (block, s) in self.params.initial_sigma.iter().enumerate() {
            for k in 0..3 {
                self.p[(3 * block + k, 3 * block + k)] = s * s;
            }
        }
        self.stats = EkfStats::default();
    }

    fn propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let a = error_transition(&self.x, accel, gyro, dt);
        self.p = a * self.p * a.transpose();
        add_imu_noise(&mut self.p, &self.params, dt);
        self.x.propagate(accel, gyro, dt, &self.g_w);
    }

    fn update(&mut self, observations: &[MatchedObservation], _dt: f64) {
        if observations.is_empty() {
            return;
        }
        let focal = self.camera.focal();
        let r = self.x.q.to_rotation_matrix().into_inner();
        let r_t = r.transpose();
        let mut dx = V15::zeros();
        let sig2 = self.params.pixel_sigma * self.params.pixel_sigma;
        for o in observations {
            let y = r_t * (o.world - self.x.p);
            let xc = o.rel_r.tr_mul(&(y - o.rel_p));
            if xc.z < 0.05 {
                continue;
            }
            let iz = 1.0 / xc.z;
            let (u, v) = (xc.x * iz, xc.y * iz);
            let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal;
            let drt = o.rel_r.transpose();
            let mut h = SMatrix::<f64, 2, 15>::zeros();
            h.fixed_view_mut::<2, 3>(0, 0)
                .copy_from(&(jp * (-(drt * r_t))));
            h.fixed_view_mut::<2, 3>(0, 6)
                .copy_from(&(jp * (drt * y.cross_matrix())));
            let jw = jp * drt * r_t;
            let rn = Matrix2::identity() * sig2 + jw * o.world_cov * jw.transpose();
            // Residual against the correction accumulated so far in this frame.
            let nu = Vector2::new(o.uv.0 - u, o.uv.1 - v) * focal - h * dx;
            let ph = self.p * h.transpose();
            let s = h * ph + rn;
            let Some(s_inv) = s.try_inverse() else {
                continue;
            };
            let d2 = (nu.transpose() * s_inv * nu)[0];
            if d2.is_nan() || d2 > self.params.gate_chi2 {
                self.stats.gated += 1;
                continue;
            }
            let k = ph * s_inv;
            dx += k * nu;
            self.p -= k * s * k.transpose();
            self.stats.applied += 1;
        }
        self.p = (self.p + self.p.transpose()) * 0.5;
        // Inject.
        self.x.p += Vector3::new(dx[0], dx[1], dx[2]);
        self.x.v += Vector3::new(dx[3], dx[4], dx[5]);
        self.x.q *= nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(dx[6], dx[7], dx[8]));
        self.x.bg += Vector3::new(dx[9], dx[10], dx[11]);
        self.x.ba += Vector3::new(dx[12], dx[13], dx[14]);
    }

    fn estimate(&self) -> (NavState, Matrix6<f64>) {
        let mut c = Matrix6::zeros();
        c.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.p.fixed_view::<3, 3>(0, 0));
        c.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&self.p.fixed_view::<3, 3>(6, 6));
        c.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&self.p.fixed_view::<3, 3>(0, 6));
        c.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&self.p.fixed_view::<3, 3>(6, 0));
        (self.x, c)
    }

    fn name(&self) -> &'static str {
        "ekf"
    }
}

/// The EKF stage: [`VioStage`] over an [`Eskf`].
pub type EkfStage = VioStage<Eskf>;

/// Builds an [`EkfStage`] starting at `initial` at `t0`.
pub fn ekf_stage(
    ekf: EkfParams,
    vio: VioParams,
    camera: PinholeCamera,
    initial: NavState,
    t0: Timestamp,
) -> Result<EkfStage, ParamError> {
    VioStage::new(Eskf::new(ekf, camera)?, camera, vio, initial, t0)
}
