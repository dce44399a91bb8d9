//! The EKF baseline with a window of cloned camera poses in its state, so that the bearings of
//! landmarks that are not mature yet constrain attitude and biases: a multi-state constraint
//! Kalman filter (MSCKF, Mourikis & Roumeliotis 2007) on top of the error-state EKF of the
//! [parent module](super) (paper 001 §2.2.3, eqs. 2.4–2.5: the same prediction and update,
//! on a larger state).
//!
//! # Why
//!
//! The plain [`Eskf`](super::Eskf) uses only the shared map's mature landmarks, at the map's
//! estimate, as if they were fixed points: the camera pose a landmark was anchored at is in no
//! state. With an initial gyro-bias error the landmarks created in the first half second (none
//! of them mature) are placed with the drifting attitude, and by the time they mature they
//! agree with it; their observations then hold the attitude where dead reckoning took it, and
//! the bias is never observed. Here every camera pose that observed a feature stays in the
//! state until the feature is used, so the constraint is between states the filter knows the
//! correlations of: the rotation between two clones measured by the bearings against the same
//! rotation integrated from the gyro is what observes the bias.
//!
//! # State
//!
//! The 15-dimensional error state of the ESKF, `δp, δv, δθ, δb_g, δb_a`, followed by
//! `window` clone slots of `(δp_c, δθ_c)` (world position, camera-frame rotation error
//! `R_c = R̂_c Exp(δθ_c)`; the camera is the body frame in this crate's model). Every
//! `clone_every`-th measurement frame the current pose is cloned into the slot of the oldest
//! clone (stochastic cloning, `P ← [I; J] P [I; J]ᵀ` with `J` selecting `δp, δθ`); the IMU
//! propagates the 15-block and its cross-covariance with the clones (`P_IC ← Φ P_IC`), clones
//! are constant.
//!
//! # Features
//!
//! An observation of an immature landmark of the shared map, at a clone frame, is kept with its
//! clone, its normalised coordinates and its relative motion to the frame time (the camera at
//! the observation is `R_c ΔR_j`, `p_c + R_c Δp_j`). A feature is used once its track is not
//! seen at a clone frame (lost, or its landmark matured and is now used directly), when it has
//! been seen in `window` clones, or before its oldest clone's slot is reused: it is
//! triangulated by Gauss–Newton in anchored inverse depth over its cameras (initialised from the
//! first bearing and the shared map's depth), rejected if behind a camera, outside
//! `[min_depth, max_depth]` or with an RMS reprojection error above `triangulation_px`;
//! otherwise its stacked residual `r = H_x δx + H_f δX + n` is projected on the left null space
//! of `H_f` (three Householder reflections), which removes the point: `r₀ = H₀ δx + n₀`,
//! `n₀ ~ 𝒩(0, σ² I)`, `2m − 3` rows for `m` observations. The update is gated by
//! `χ²_{2m−3}(gate_probability)` (Wilson–Hilferty) and applied as a standard EKF update.
//! Landmarks of a known map (localisation) are used as by the ESKF (sequential 2 × 2 updates
//! against the given point and covariance). The shared map's own mature landmarks are not used
//! by default ([`MsckfParams::use_mature`]): their errors are correlated with the poses that
//! built them, which no state holds — the defect described above, and on the tuning flights the
//! largest error source of the ESKF. The filter is then visual-inertial odometry.
//!
//! Corrections are accumulated over the frame (each later residual against the accumulated
//! correction, as in the ESKF) and injected into the nominal state and the clones once.
//! Unlike the ESKF this filter allocates in its updates (dynamic matrices): it is a baseline,
//! not on the particle filter's allocation-free path.

use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Matrix6, SMatrix, UnitQuaternion, Vector3};

use super::{EkfParams, add_imu_noise, error_transition};
use crate::estimate::camera::PinholeCamera;
use crate::estimate::imu::{NavState, gravity_world};
use crate::estimate::vio::{MatchedObservation, VioFilter, VioParams, VioStage};
use crate::event::Timestamp;
use crate::params::ParamError;

type M15 = SMatrix<f64, 15, 15>;

/// Parameters of the [`Msckf`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MsckfParams {
    /// The IMU noise, pixel noise, mature-landmark gate and initial uncertainty, as the ESKF's.
    pub ekf: EkfParams,
    /// Clone slots. Default 30.
    pub window: usize,
    /// Clone every this many measurement frames. Default 3 (30 ms at 100 Hz frames: a 0.9 s
    /// window). Chosen on the tuning flights 1001–1010 (30 s, position RMSE mean ± sd):
    /// window × every = 10 × 1: 21.7 ± 5.0 cm, 10 × 3: 14.8 ± 4.7, 10 × 5: 13.2 ± 3.5,
    /// 20 × 3: 11.8 ± 2.1, 20 × 5: 11.7 ± 3.3, 30 × 3: 10.1 ± 2.4, 30 × 5: 11.3 ± 2.6,
    /// 40 × 3: 9.8 ± 1.9 at three times the cost of 30 × 3.
    pub clone_every: usize,
    /// A feature is used only with this many observations (clones). Default 3.
    pub min_observations: usize,
    /// Features held at most. Default 256.
    pub max_features: usize,
    /// Gate probability of a feature's χ² test. Default 0.99.
    pub gate_probability: f64,
    /// Triangulated depth range, m. Default 0.2–40.
    pub min_depth: f64,
    /// See `min_depth`.
    pub max_depth: f64,
    /// Largest RMS reprojection error of a triangulated feature, pixels. Default 3.
    pub triangulation_px: f64,
    /// Also use the shared map's mature landmarks as the ESKF does (fixed points at the map's
    /// estimate with its covariance). Default `false`: their errors are correlated with the
    /// poses that built them, which no state holds, and they made the filter overconfident —
    /// tuning flights 1001–1010, 30 s, window 10 × 3: 44.9 ± 23.5 cm, 4.19°, position NEES
    /// 3·10⁴ with them, 14.8 ± 4.7 cm, 1.26°, NEES 1.2 without (`VIO_MSCKF_MATURE=1 cargo run --release
    /// --example vio_eval -- --tuning --only msckf`, seeds 1001–1010). Without them the filter
    /// is visual-inertial odometry: a revisited landmark does not pull drift back.
    pub use_mature: bool,
}

impl Default for MsckfParams {
    fn default() -> Self {
        MsckfParams {
            ekf: EkfParams::default(),
            window: 30,
            clone_every: 3,
            min_observations: 3,
            max_features: 256,
            gate_probability: 0.99,
            min_depth: 0.2,
            max_depth: 40.0,
            triangulation_px: 3.0,
            use_mature: false,
        }
    }
}

impl MsckfParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.ekf.validate()?;
        let err = |p, v: f64, e| Err(ParamError::new("msckf", p, v, e));
        if self.window < 2 || self.window > 64 {
            return err("window", self.window as f64, "in 2..=64");
        }
        if self.clone_every == 0 {
            return err("clone_every", 0.0, "> 0");
        }
        if self.min_observations < 2 || self.min_observations > self.window {
            return err(
                "min_observations",
                self.min_observations as f64,
                "in 2..=window",
            );
        }
        if self.max_features == 0 {
            return err("max_features", 0.0, "> 0");
        }
        if !(self.gate_probability > 0.5 && self.gate_probability < 1.0) {
            return err("gate_probability", self.gate_probability, "in (0.5, 1)");
        }
        if !(self.min_depth > 0.0 && self.max_depth > self.min_depth && self.max_depth.is_finite())
        {
            return err("min_depth", self.min_depth, "0 < min_depth < max_depth");
        }
        if !(self.triangulation_px > 0.0 && self.triangulation_px.is_finite()) {
            return err("triangulation_px", self.triangulation_px, "> 0");
        }
        Ok(())
    }
}

/// Counts of the [`Msckf`]'s updates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MsckfStats {
    /// Mature-landmark observations applied.
    pub applied: u64,
    /// Mature-landmark observations rejected by the gate.
    pub gated: u64,
    /// Features used (multi-state constraints applied).
    pub features: u64,
    /// Features rejected by the χ² gate.
    pub features_gated: u64,
    /// Features dropped: too few observations or a failed triangulation.
    pub features_dropped: u64,
}

#[derive(Clone, Copy, Debug)]
struct CloneSlot {
    r: Matrix3<f64>,
    p: Vector3<f64>,
    serial: u64,
    active: bool,
}

#[derive(Clone, Copy, Debug)]
struct FeatureObs {
    clone: u64,
    uv: (f64, f64),
    rel_r: Matrix3<f64>,
    rel_p: Vector3<f64>,
}

#[derive(Clone, Debug)]
struct Feature {
    key: (u32, u32),
    obs: Vec<FeatureObs>,
    /// Clone serial of the last observation.
    seen: u64,
    /// The shared map's estimate at the last observation (the triangulation's initial depth).
    world: Vector3<f64>,
}

/// The multi-state constraint EKF; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct Msckf {
    params: MsckfParams,
    camera: PinholeCamera,
    g_w: Vector3<f64>,
    x: NavState,
    p: DMatrix<f64>,
    dx: DVector<f64>,
    clones: Vec<CloneSlot>,
    next_clone: u64,
    frames: u64,
    features: Vec<Feature>,
    stats: MsckfStats,
}

/// `χ²_k` quantile at probability `p` (Wilson–Hilferty; within 1 % for `k ≥ 3`).
fn chi2_quantile(k: usize, p: f64) -> f64 {
    // Standard normal quantile (Acklam's rational approximation, upper region suffices: p > ½).
    let q = libm::sqrt(-2.0 * libm::log(1.0 - p));
    let z = q
        - (2.515517 + 0.802853 * q + 0.010328 * q * q)
            / (1.0 + 1.432788 * q + 0.189269 * q * q + 0.001308 * q * q * q);
    let k = k as f64;
    let a = 2.0 / (9.0 * k);
    let c = 1.0 - a + z * libm::sqrt(a);
    k * c * c * c
}

impl Msckf {
    /// A filter for observations from `camera`; fails if `params` are out of range.
    pub fn new(params: MsckfParams, camera: PinholeCamera) -> Result<Self, ParamError> {
        params.validate()?;
        let d = 15 + 6 * params.window;
        let mut f = Msckf {
            params,
            camera,
            g_w: gravity_world(),
            x: NavState::default(),
            p: DMatrix::zeros(d, d),
            dx: DVector::zeros(d),
            clones: alloc::vec![
                CloneSlot {
                    r: Matrix3::identity(),
                    p: Vector3::zeros(),
                    serial: 0,
                    active: false,
                };
                params.window
            ],
            next_clone: 0,
            frames: 0,
            features: Vec::with_capacity(params.max_features),
            stats: MsckfStats::default(),
        };
        f.reset(&NavState::default());
        Ok(f)
    }

    /// Update counts.
    pub fn stats(&self) -> MsckfStats {
        self.stats
    }

    /// The full error covariance (15 + 6 · `window`).
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// The nominal state.
    pub fn nominal(&self) -> NavState {
        self.x
    }

    /// Replaces the nominal state (covariance, clones and features are kept): for a filter
    /// that moves its estimate by more than this filter's own corrections (the particle
    /// filter's shared Gaussian part, [`pf::slam`](crate::estimate::pf::slam)).
    pub fn set_nominal(&mut self, x: &NavState) {
        self.x = *x;
    }

    /// Active clones.
    pub fn clones(&self) -> usize {
        self.clones.iter().filter(|c| c.active).count()
    }

    fn augment(&mut self) -> u64 {
        let serial = self.next_clone;
        self.next_clone += 1;
        let slot = (serial % self.params.window as u64) as usize;
        if self.clones[slot].active {
            // Use every feature that still needs the clone about to be replaced.
            let old = self.clones[slot].serial;
            let mut i = self.features.len();
            while i > 0 {
                i -= 1;
                if self.features[i].obs.iter().any(|o| o.clone == old) {
                    let f = self.features.swap_remove(i);
                    self.use_feature(&f);
                }
            }
        }
        let d = self.p.nrows();
        let o = 15 + 6 * slot;
        self.p.view_mut((o, 0), (6, d)).fill(0.0);
        self.p.view_mut((0, o), (d, 6)).fill(0.0);
        let mut rows = DMatrix::zeros(6, d);
        rows.view_mut((0, 0), (3, d))
            .copy_from(&self.p.view((0, 0), (3, d)));
        rows.view_mut((3, 0), (3, d))
            .copy_from(&self.p.view((6, 0), (3, d)));
        for (a, ra) in [(0usize, 0usize), (3, 6)] {
            for (b, rb) in [(0usize, 0usize), (3, 6)] {
                rows.view_mut((a, o + b), (3, 3))
                    .copy_from(&self.p.view((ra, rb), (3, 3)));
            }
        }
        self.p.view_mut((o, 0), (6, d)).copy_from(&rows);
        self.p.view_mut((0, o), (d, 6)).copy_from(&rows.transpose());
        self.clones[slot] = CloneSlot {
            r: self.x.q.to_rotation_matrix().into_inner(),
            p: self.x.p,
            serial,
            active: true,
        };
        serial
    }

    fn clone_of(&self, serial: u64) -> Option<(usize, &CloneSlot)> {
        let slot = (serial % self.params.window as u64) as usize;
        let c = &self.clones[slot];
        (c.active && c.serial == serial).then_some((slot, c))
    }

    /// Gauss–Newton in anchored inverse depth; the point in the world, or `None`.
    fn triangulate(
        &self,
        cams: &[(Matrix3<f64>, Vector3<f64>)],
        f: &Feature,
    ) -> Option<Vector3<f64>> {
        let (ra, pa) = cams[0];
        let uv0 = f.obs[0].uv;
        let depth0 = (ra.transpose() * (f.world - pa)).z;
        let mut x = Vector3::new(
            uv0.0,
            uv0.1,
            if depth0 > self.params.min_depth {
                1.0 / depth0
            } else {
                1.0 / 3.0
            },
        );
        let mut sq = 0.0;
        for _ in 0..10 {
            let mut a = Matrix3::zeros();
            let mut b = Vector3::zeros();
            sq = 0.0;
            for ((r, p), o) in cams.iter().zip(&f.obs) {
                let r_ja = r.transpose() * ra;
                let t_ja = r.transpose() * (pa - p);
                let h = r_ja * Vector3::new(x.x, x.y, 1.0) + t_ja * x.z;
                if h.z < 1e-6 {
                    return None;
                }
                let iz = 1.0 / h.z;
                let (u, v) = (h.x * iz, h.y * iz);
                let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz);
                let j = jp
                    * Matrix3::from_columns(&[r_ja.column(0).into(), r_ja.column(1).into(), t_ja]);
                let res = nalgebra::Vector2::new(o.uv.0 - u, o.uv.1 - v);
                sq += res.norm_squared();
                a += j.transpose() * j;
                b += j.transpose() * res;
            }
            let step = a.try_inverse()? * b;
            x += step;
            if step.norm() < 1e-9 {
                break;
            }
        }
        let depth = 1.0 / x.z;
        let focal = self.camera.focal();
        let rms_px = libm::sqrt(sq / cams.len() as f64) * focal;
        if !(x.z > 0.0
            && depth >= self.params.min_depth
            && depth <= self.params.max_depth
            && rms_px <= self.params.triangulation_px)
        {
            return None;
        }
        Some(pa + ra * Vector3::new(x.x, x.y, 1.0) * depth)
    }

    /// The multi-state constraint of one feature; see the [module docs](self).
    fn use_feature(&mut self, f: &Feature) {
        let mut cams: Vec<(Matrix3<f64>, Vector3<f64>)> = Vec::with_capacity(f.obs.len());
        let mut slots: Vec<usize> = Vec::with_capacity(f.obs.len());
        for o in &f.obs {
            let Some((slot, c)) = self.clone_of(o.clone) else {
                self.stats.features_dropped += 1;
                return;
            };
            cams.push((c.r * o.rel_r, c.p + c.r * o.rel_p));
            slots.push(slot);
        }
        if f.obs.len() < self.params.min_observations {
            self.stats.features_dropped += 1;
            return;
        }
        let Some(world) = self.triangulate(&cams, f) else {
            self.stats.features_dropped += 1;
            return;
        };
        let d = self.p.nrows();
        let n = 2 * f.obs.len();
        let focal = self.camera.focal();
        // [H_f | H_x | r], pixels.
        let mut m = DMatrix::zeros(n, 3 + d + 1);
        for (k, (o, &slot)) in f.obs.iter().zip(&slots).enumerate() {
            let c = &self.clones[slot];
            let r_t = c.r.transpose();
            let y = r_t * (world - c.p);
            let xc = o.rel_r.tr_mul(&(y - o.rel_p));
            if xc.z < 0.05 {
                self.stats.features_dropped += 1;
                return;
            }
            let iz = 1.0 / xc.z;
            let (u, v) = (xc.x * iz, xc.y * iz);
            let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal;
            let drt = o.rel_r.transpose();
            let hf = jp * drt * r_t;
            let col = 3 + 15 + 6 * slot;
            m.view_mut((2 * k, 0), (2, 3)).copy_from(&hf);
            m.view_mut((2 * k, col), (2, 3)).copy_from(&(-hf));
            m.view_mut((2 * k, col + 3), (2, 3))
                .copy_from(&(jp * drt * y.cross_matrix()));
            m[(2 * k, 3 + d)] = (o.uv.0 - u) * focal;
            m[(2 * k + 1, 3 + d)] = (o.uv.1 - v) * focal;
        }
        // Residual against the correction accumulated in this frame.
        let hdx = m.view((0, 3), (n, d)) * &self.dx;
        for k in 0..n {
            m[(k, 3 + d)] -= hdx[k];
        }
        // Left null space of H_f: three Householder reflections.
        for k in 0..3 {
            let norm = m.view((k, k), (n - k, 1)).norm();
            if norm < 1e-12 {
                continue;
            }
            let alpha = if m[(k, k)] > 0.0 { -norm } else { norm };
            let mut v = m.view((k, k), (n - k, 1)).into_owned();
            v[0] -= alpha;
            let vn = v.norm();
            if vn < 1e-12 {
                continue;
            }
            v /= vn;
            let mut rows = m.view_mut((k, 0), (n - k, 3 + d + 1));
            let w = v.transpose() * &rows;
            rows -= &v * w * 2.0;
        }
        let n0 = n - 3;
        let h0 = m.view((3, 3), (n0, d)).into_owned();
        let r0 = m.view((3, 3 + d), (n0, 1)).into_owned();
        let ph = &self.p * h0.transpose();
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        let s = &h0 * &ph + DMatrix::identity(n0, n0) * sig2;
        let Some(chol) = s.clone().cholesky() else {
            self.stats.features_dropped += 1;
            return;
        };
        let s_inv_r = chol.solve(&r0);
        let d2 = (r0.transpose() * &s_inv_r)[0];
        if d2.is_nan() || d2 > chi2_quantile(n0, self.params.gate_probability) {
            self.stats.features_gated += 1;
            return;
        }
        // K = P Hᵀ S⁻¹; dx += K r; P −= K S Kᵀ = P Hᵀ S⁻¹ H P.
        let kt = chol.solve(&ph.transpose());
        self.dx += kt.transpose() * r0;
        self.p -= &ph * kt;
        self.stats.features += 1;
    }

    fn update_mature(&mut self, o: &MatchedObservation) {
        let focal = self.camera.focal();
        let r = self.x.q.to_rotation_matrix().into_inner();
        let r_t = r.transpose();
        let y = r_t * (o.world - self.x.p);
        let xc = o.rel_r.tr_mul(&(y - o.rel_p));
        if xc.z < 0.05 {
            return;
        }
        let iz = 1.0 / xc.z;
        let (u, v) = (xc.x * iz, xc.y * iz);
        let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal;
        let drt = o.rel_r.transpose();
        // Without clones only the 15-block is non-zero: work on it alone (localisation).
        let d = if self.clones.iter().any(|c| c.active) {
            self.p.nrows()
        } else {
            15
        };
        let mut h = DMatrix::zeros(2, d);
        h.view_mut((0, 0), (2, 3)).copy_from(&(jp * (-(drt * r_t))));
        h.view_mut((0, 6), (2, 3))
            .copy_from(&(jp * (drt * y.cross_matrix())));
        let jw = jp * drt * r_t;
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        let rn = nalgebra::Matrix2::identity() * sig2 + jw * o.world_cov * jw.transpose();
        let hdx = &h * self.dx.rows(0, d);
        let nu =
            nalgebra::Vector2::new((o.uv.0 - u) * focal - hdx[0], (o.uv.1 - v) * focal - hdx[1]);
        let ph = self.p.view((0, 0), (d, d)) * h.transpose();
        let hph = &h * &ph;
        let s = nalgebra::Matrix2::new(
            hph[(0, 0)] + rn[(0, 0)],
            hph[(0, 1)] + rn[(0, 1)],
            hph[(1, 0)] + rn[(1, 0)],
            hph[(1, 1)] + rn[(1, 1)],
        );
        let Some(s_inv) = s.try_inverse() else {
            return;
        };
        let d2 = (nu.transpose() * s_inv * nu)[0];
        if d2.is_nan() || d2 > self.params.ekf.gate_chi2 {
            self.stats.gated += 1;
            return;
        }
        let s_inv_d = DMatrix::from_column_slice(2, 2, s_inv.as_slice());
        let k = &ph * s_inv_d;
        let mut dx = self.dx.rows_mut(0, d);
        dx += &k * DVector::from_column_slice(nu.as_slice());
        let mut p = self.p.view_mut((0, 0), (d, d));
        p -= &k * ph.transpose();
        self.stats.applied += 1;
    }

    fn inject(&mut self) {
        let dx = &self.dx;
        let v3 = |o: usize| Vector3::new(dx[o], dx[o + 1], dx[o + 2]);
        self.x.p += v3(0);
        self.x.v += v3(3);
        self.x.q *= UnitQuaternion::from_scaled_axis(v3(6));
        self.x.bg += v3(9);
        self.x.ba += v3(12);
        for (s, c) in self.clones.iter_mut().enumerate() {
            if c.active {
                let o = 15 + 6 * s;
                c.p += v3(o);
                c.r *= UnitQuaternion::from_scaled_axis(v3(o + 3))
                    .to_rotation_matrix()
                    .into_inner();
            }
        }
        self.dx.fill(0.0);
        let pt = self.p.transpose();
        self.p += pt;
        self.p *= 0.5;
    }
}

impl VioFilter for Msckf {
    fn reset(&mut self, state: &NavState) {
        self.x = *state;
        self.p.fill(0.0);
        for (block, s) in self.params.ekf.initial_sigma.iter().enumerate() {
            for k in 0..3 {
                self.p[(3 * block + k, 3 * block + k)] = s * s;
            }
        }
        self.dx.fill(0.0);
        for c in &mut self.clones {
            c.active = false;
        }
        self.features.clear();
        self.frames = 0;
        self.stats = MsckfStats::default();
    }

    fn propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let a = error_transition(&self.x, accel, gyro, dt);
        let mut pii: M15 = self.p.fixed_view::<15, 15>(0, 0).into_owned();
        pii = a * pii * a.transpose();
        add_imu_noise(&mut pii, &self.params.ekf, dt);
        self.p.fixed_view_mut::<15, 15>(0, 0).copy_from(&pii);
        // The cross-covariance with the clones (zero without an active clone: localisation,
        // or the particle filter's shared part before its first clone).
        if self.clones.iter().any(|c| c.active) {
            let c = self.p.ncols() - 15;
            let pic = a * self.p.view((0, 15), (15, c));
            self.p.view_mut((0, 15), (15, c)).copy_from(&pic);
            self.p
                .view_mut((15, 0), (c, 15))
                .copy_from(&pic.transpose());
        }
        self.x.propagate(accel, gyro, dt, &self.g_w);
    }

    fn update(&mut self, observations: &[MatchedObservation], _dt: f64) {
        if observations.is_empty() {
            return;
        }
        self.frames += 1;
        // Clones only serve features: none when no immature landmark is observed (localisation
        // against a known map, where this filter reduces to the ESKF).
        let clone_now = (self.frames - 1) % self.params.clone_every as u64 == 0
            && observations.iter().any(|o| !o.mature && o.slot.is_some());
        self.dx.fill(0.0);
        let serial = clone_now.then(|| self.augment());
        // Known landmarks (no slot: localisation against a known map) are fixed points indeed.
        let use_mature = self.params.use_mature;
        for o in observations
            .iter()
            .filter(|o| o.slot.is_none() || (use_mature && o.mature))
        {
            self.update_mature(o);
        }
        if let Some(serial) = serial {
            for o in observations.iter().filter(|o| !o.mature) {
                let Some(slot) = o.slot else { continue };
                let key = (slot.index, slot.serial);
                let obs = FeatureObs {
                    clone: serial,
                    uv: o.uv,
                    rel_r: o.rel_r,
                    rel_p: o.rel_p,
                };
                if let Some(f) = self.features.iter_mut().find(|f| f.key == key) {
                    if f.seen != serial {
                        f.obs.push(obs);
                        f.seen = serial;
                        f.world = o.world;
                    }
                } else if self.features.len() < self.params.max_features {
                    let mut v = Vec::with_capacity(self.params.window);
                    v.push(obs);
                    self.features.push(Feature {
                        key,
                        obs: v,
                        seen: serial,
                        world: o.world,
                    });
                }
            }
            // Lost at this clone, or seen in the whole window: use it now.
            let window = self.params.window;
            let mut i = self.features.len();
            while i > 0 {
                i -= 1;
                let f = &self.features[i];
                if f.seen != serial || f.obs.len() >= window {
                    let f = self.features.swap_remove(i);
                    self.use_feature(&f);
                }
            }
        }
        self.inject();
    }

    fn estimate(&self) -> (NavState, Matrix6<f64>) {
        let mut c = Matrix6::zeros();
        for (a, ra) in [(0usize, 0usize), (3, 6)] {
            for (b, rb) in [(0usize, 0usize), (3, 6)] {
                c.fixed_view_mut::<3, 3>(a, b)
                    .copy_from(&self.p.view((ra, rb), (3, 3)));
            }
        }
        (self.x, c)
    }

    fn name(&self) -> &'static str {
        "msckf"
    }

    fn immature_observations(&self) -> bool {
        true
    }
}

/// The MSCKF stage: [`VioStage`] over an [`Msckf`].
pub type MsckfStage = VioStage<Msckf>;

/// Builds an [`MsckfStage`] starting at `initial` at `t0`.
pub fn msckf_stage(
    params: MsckfParams,
    vio: VioParams,
    camera: PinholeCamera,
    initial: NavState,
    t0: Timestamp,
) -> Result<MsckfStage, ParamError> {
    VioStage::new(Msckf::new(params, camera)?, camera, vio, initial, t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::ekf::Eskf;
    use crate::estimate::vio::LandmarkSlot;

    #[test]
    fn chi2_quantiles_match_the_tables() {
        for (k, q) in [(3, 11.345), (5, 15.086), (9, 21.666), (17, 33.409)] {
            let got = chi2_quantile(k, 0.99);
            assert!((got - q).abs() < 0.01 * q, "k {k}: {got} vs {q}");
        }
    }

    /// A camera moving at 1 m/s along x while turning slowly about its optical axis, looking at
    /// 60 points 3–6 m ahead; exact IMU readings from a true gyro bias of 0.5 °/s that the
    /// filter starts without. Every landmark is immature: the front end hands the ESKF none of
    /// them (`feed = false`).
    fn run<F: VioFilter>(f: &mut F, seconds: f64, feed: bool) -> (f64, f64) {
        let bias = Vector3::new(0.0, 0.5f64.to_radians(), 0.0);
        let omega = Vector3::new(0.02, -0.03, 0.05);
        let vel = Vector3::new(1.0, 0.0, 0.2);
        let g = gravity_world();
        let mut rng = crate::rng::SeededRng::new(7);
        let points: Vec<Vector3<f64>> = (0..60)
            .map(|_| {
                Vector3::new(
                    rng.unit() * 8.0 - 2.0,
                    rng.unit() * 4.0 - 2.0,
                    3.0 + rng.unit() * 3.0,
                )
            })
            .collect();
        let truth = |t: f64| -> (UnitQuaternion<f64>, Vector3<f64>) {
            (UnitQuaternion::from_scaled_axis(omega * t), vel * t)
        };
        let start = NavState {
            v: vel,
            ..NavState::default()
        };
        f.reset(&start);
        let cam = PinholeCamera::DVS240;
        let dt = 0.005;
        let steps = (seconds / dt) as usize;
        let mut obs = Vec::new();
        for k in 0..steps {
            let t = k as f64 * dt;
            let (q, _) = truth(t + 0.5 * dt);
            // Constant velocity: specific force −g in the body frame.
            let accel = q.inverse() * (-g);
            f.propagate(&accel, &(omega + bias), dt);
            if k % 2 == 1 {
                let (q, p) = truth(t + dt);
                let rt = q.inverse();
                obs.clear();
                for (i, x) in points.iter().enumerate() {
                    let c = rt * (x - p);
                    let Some((px, py)) = cam.project(&c) else {
                        continue;
                    };
                    if !cam.contains(px, py, 2.0) {
                        continue;
                    }
                    obs.push(MatchedObservation {
                        uv: cam.normalize(px, py),
                        px: (px, py),
                        world: p + q * (c * (3.0 / c.z)),
                        world_cov: Matrix3::identity(),
                        rel_r: Matrix3::identity(),
                        rel_p: Vector3::zeros(),
                        slot: Some(LandmarkSlot {
                            index: i as u32,
                            serial: 0,
                        }),
                        mature: false,
                    });
                }
                if !feed {
                    obs.clear();
                }
                f.update(&obs, 0.01);
            }
        }
        let (x, _) = f.estimate();
        let (q, _) = truth(steps as f64 * dt);
        (
            (x.q.inverse() * q).angle().to_degrees(),
            (x.bg - bias).norm().to_degrees(),
        )
    }

    #[test]
    fn bearings_of_immature_landmarks_observe_the_gyro_bias() {
        let cam = PinholeCamera::DVS240;
        let mut ekf = Eskf::new(EkfParams::default(), cam).unwrap();
        let (rot_ekf, bias_ekf) = run(&mut ekf, 8.0, false);
        // A short window keeps the debug-build test fast.
        let params = MsckfParams {
            window: 10,
            clone_every: 3,
            ..MsckfParams::default()
        };
        let mut msckf = Msckf::new(params, cam).unwrap();
        let (rot, bias) = run(&mut msckf, 8.0, true);
        // Dead reckoning: 0.5 °/s for 4 s; the bias error stays 0.5 °/s.
        assert!(rot_ekf > 1.5 && bias_ekf > 0.45, "{rot_ekf}° {bias_ekf}°/s");
        assert!(msckf.stats().features > 100, "{:?}", msckf.stats());
        assert!(bias < 0.15, "bias error {bias}°/s, {:?}", msckf.stats());
        assert!(rot < 0.5 * rot_ekf, "{rot}° vs dead reckoning {rot_ekf}°");
    }

    #[test]
    fn bad_parameters_are_errors() {
        for p in [
            MsckfParams {
                window: 1,
                ..MsckfParams::default()
            },
            MsckfParams {
                clone_every: 0,
                ..MsckfParams::default()
            },
            MsckfParams {
                window: 4,
                min_observations: 5,
                ..MsckfParams::default()
            },
            MsckfParams {
                gate_probability: 1.0,
                ..MsckfParams::default()
            },
            MsckfParams {
                min_depth: 5.0,
                max_depth: 1.0,
                ..MsckfParams::default()
            },
        ] {
            assert!(Msckf::new(p, PinholeCamera::DVS240).is_err(), "{p:?}");
        }
    }
}
