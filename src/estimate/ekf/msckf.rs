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
//! first bearing and the shared map's depth). Its observations that the triangulated point
//! does not explain — a reprojection error above `feature_outlier_px` on either axis, a jump of
//! the tracker — are removed first, the worst one at a time with a new triangulation after
//! each ([`MsckfParams::feature_outlier_px`]); the feature is then rejected if behind a camera,
//! outside `[min_depth, max_depth]` or with an RMS reprojection error above `triangulation_px`;
//! otherwise its stacked residual `r = H_x δx + H_f δX + n` is projected on the left null space
//! of `H_f` (three Householder reflections), which removes the point: `r₀ = H₀ δx + n₀`,
//! `n₀ ~ 𝒩(0, σ² I)`, `2m − 3` rows for `m` observations. The feature is gated by
//! `χ²_{2m−3}(gate_probability)` (Wilson–Hilferty) on the statistic of its projected rows,
//! computed from the feature's own 6 × 6 clone blocks of `P` (see `Msckf::feature_rows`).
//! The rows of all the features used in a frame are stacked and applied as **one** standard
//! EKF update (`P ← P − K S Kᵀ`, a symmetric rank-`rows` downdate), on the columns of the
//! clones they touch only (`H₀` is zero elsewhere) — the same update as one feature after the
//! other for a linear model, with the features' gates against the frame's prior covariance.
//! Landmarks of a known map (localisation) are used as by the ESKF (sequential 2 × 2 updates
//! against the given point and covariance). The shared map's own mature landmarks are not used
//! by default ([`MsckfParams::use_mature`]): their errors are correlated with the poses that
//! built them, which no state holds — the defect described above, and on the tuning flights the
//! largest error source of the ESKF. Without SLAM features (below) the filter is then
//! visual-inertial odometry.
//!
//! # SLAM features (the hybrid MSCKF/EKF-SLAM)
//!
//! The features above are odometry: each track is used once, through the null space, over
//! the 0.9 s window, and a corner that comes back into view constrains nothing older. Li &
//! Mourikis' hybrid filter (Li & Mourikis, "Optimization-based estimator design for
//! vision-aided inertial navigation", RSS 2012, §IV; OpenVINS' SLAM features) keeps a bounded
//! number `L` ([`MsckfParams::slam_features`]) of long-lived points **in the state**, with
//! their cross-covariances: the state becomes `[15 | 6W clones | 3L points]`, sized at
//! construction. This is paper 001 §2.2's EKF-SLAM (eqs. 2.4–2.5 on the joint state of
//! vehicle and landmarks) restricted to `L` landmarks, on top of the MSCKF.
//!
//! - **Parameterisation: global XYZ** (`X = X̂ + δX`, world frame). A point enters the state
//!   only after the window has given it parallax (at least `slam_min_observations` clones,
//!   default 10, i.e. ≥ 0.3 s of flight, and a standard deviation along its ray of at most
//!   `slam_max_relative_sigma` of its distance), so its Gaussian in XYZ is not the long
//!   banana of a first sighting that anchored inverse depth exists for; and a global point
//!   needs no anchor clone, which would leave the window after 0.9 s and force an anchor
//!   change (a Jacobian of the re-anchoring and a covariance transform) for every
//!   long-lived feature.
//! - **Delayed initialisation.** A feature used by the MSCKF update with at least
//!   `slam_min_observations` observations, which passed its χ² gate, is split by the same
//!   three Householder reflections: the first three rows `[R_f | H_x1 | r₁]` (`R_f`
//!   invertible) give the point its mean `X̂ + R_f⁻¹ r₁`, covariance
//!   `R_f⁻¹ (H_x1 P H_x1ᵀ + σ² I) R_f⁻ᵀ` and cross-covariance `−R_f⁻¹ H_x1 P` with the whole
//!   state (`Msckf::initialise_slam`); the other `2m − 3` rows update the state as before,
//!   in the same batch (they then also move the point through its cross-covariance). Unit
//!   test: the initial covariance is consistent (NEES 3 over repeated draws of the clone
//!   errors and the pixel noise).
//! - **Updates.** Every `clone_every`-th frame each observation of a SLAM feature (keyed by
//!   the shared map's landmark slot and serial, so a corner re-detected under a new track id
//!   and re-identified by the map is the same feature — the loop closure) is one standard
//!   EKF observation `r = H_p δp + H_θ δθ + H_X δX + n` at the update-time pose, gated by
//!   `χ²₂(gate_probability)` on its own 9 × 9 block of `P` (`Msckf::slam_rows`), and its two
//!   rows join the frame's batch: still **one** Kalman update per frame, on the touched
//!   columns (clones, the pose, the points). Observations of SLAM features are no longer
//!   MSCKF features.
//! - **Marginalisation.** A SLAM feature leaves the state (its rows and columns dropped —
//!   zeroed in the fixed-size `P`, which is exactly the Gaussian marginal of the rest) when a
//!   new one needs its slot and it is the least recently observed (not in this frame), or
//!   after `slam_max_misses` consecutive gated observations.
//! - **First-estimates Jacobians** ([`MsckfParams::slam_first_estimates`], Huang, Mourikis &
//!   Roumeliotis 2010): a point's observation Jacobians are evaluated at its first estimate,
//!   its residuals at the current one. Without it the re-linearised filter gains spurious
//!   information in the unobservable yaw and global position and locks their errors in: on
//!   the tuning flights the orientation error doubled (below).
//! - **Default on, `L = 30`, with first estimates**: tuning flights 1001–1010 (30 s), position
//!   RMSE, orientation RMSE (`cargo run --release --example vio_eval -- --tuning --only
//!   64,msckf`; `VIO_MSCKF_SLAM=L`, `VIO_MSCKF_SLAM_NOFEJ`): MSCKF-EKF 10.11 ± 2.42 cm, 0.66°
//!   without SLAM features; 9.02 ± 1.79 cm, 1.25° with them at the current estimate;
//!   **7.54 ± 1.69 cm, 0.59° with first estimates** (L = 20: 7.67, L = 50: 7.55 cm). The PF
//!   (N = 64), whose shared part is this filter: 10.19 ± 2.32 cm, 0.65° → 9.36 ± 1.74 cm,
//!   1.33° → **7.73 ± 2.40 cm, 0.67°**. About 1.5× the time per update. `slam_features = 0`
//!   is the odometry of before, bit for bit.
//! - **Where the error comes from (slam-7, tuning flights, `VIO_TRACE=1 … vio_eval --tuning
//!   --only 64,msckf`):** a drift that grows (position RMSE per 5 s bin, over the ten
//!   flights: 3.0, 6.7, 8.1, 8.5, 9.7, 8.5 cm for the MSCKF-EKF), mostly yaw (0.67° RMSE about
//!   gravity against 0.10° of tilt); the MSCKF-EKF is not over-confident (mean position NEES
//!   0.6–2.2 per bin). **No SLAM point is ever observed again after an absence of a second**
//!   ([`MsckfStats::slam_revisits`] = 0 on all ten flights, also with `L = 100`): ~40 points
//!   a second are initialised and least-recently-seen marginalisation drops each within a
//!   second of its last sighting, so the SLAM features are long tracks, not loop closures.
//! - **Kept points** ([`MsckfParams::slam_keepers`], off by default): points that would be
//!   marginalised but have enough updates stay through their absence, and are revisited (≈ 80
//!   revisits per flight with 20 of 30 kept). On four tuning flights that brought the error to
//!   2.9–4.0 cm; on three others it diverged (20–27 cm, NEES > 100 after the first revisit):
//!   mean 10.54 ± 8.83 cm. Against the ground truth (`VIO_ASSOC=1`), up to 90 % of the shared
//!   map's re-identifications after ≥ 1 s pick a neighbouring checker corner on the bad
//!   flights (the drift is a good part of the corner spacing, and the wrong corner's residual
//!   is small by construction), but even with those tracks removed one flight still diverged
//!   (`VIO_ASSOC=oracle`: 7.19 ± 5.15 cm). Not kept as the default.
//! - **IMU transition at first estimates** ([`MsckfParams::imu_first_estimates`], off by
//!   default; unit test: it keeps the four unobservable directions exactly): 7.52 ± 1.74 cm
//!   at 1 px, 7.21 ± 2.20 cm at 0.7 px (against 6.91 without it); it did not stop the kept
//!   points' divergence either (10.77 ± 8.36 cm).
//! - **Pixel noise 0.7 px** (slam-7 default, see [`MsckfParams::ekf`]): 7.54 → **6.91 ± 2.23
//!   cm**, 0.59° → 0.56° (MSCKF-EKF); the PF (N = 64) 7.73 → 7.43 ± 2.97 cm.
//!
//! Corrections are accumulated over the frame (each later residual against the accumulated
//! correction, as in the ESKF) and injected into the nominal state and the clones once.
//!
//! # Cost, and no allocation
//!
//! Every buffer is sized at construction (`W` clones and `L` SLAM features: the feature lists
//! come from a pool of `max_features` lists of `W` observations; the batch's matrices in a
//! workspace of at most `6W + 2L` rows over `d = 15 + 6W + 3L` columns; the products by
//! [`dense`](super::dense), since nalgebra's product of dynamic matrices allocates): an
//! update allocates nothing (`tests/alloc_free.rs`). The IMU's
//! transition is applied to the cross-covariance of the 15-state with the clones once per
//! update (`P_IC ← (Φ_k ⋯ Φ_1) P_IC`, the points included), not per IMU sample. The batch
//! keeps the sparsity of `H₀` (blocks of rows over one range of columns: a feature's run of
//! clones, a SLAM point's three columns, the SLAM rows' pose columns), and a feature's
//! `H₀ P` comes from its factors `Q⊥ᵀ (H_x P)` (`H_x` block-diagonal, `Q⊥ᵀ` its three
//! Householder reflections): `O(m d)` per feature of `m` observations instead of `O(m² d)`.
//! What remains is `O(d² · rows)`, the downdate `P − Z Zᵀ`: with `L = 30`, `d` is 285
//! instead of 195, and the SLAM rows add up to `2L` rows per update frame.

use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Matrix6, SMatrix, UnitQuaternion, Vector3};

use super::dense::{
    Block, GemmOperands, Lhs, SolveOperands, backward_solve, cholesky_in_place, downdate_sym,
    forward_solve, gemm_acc, mirror_upper, set_rows_and_mirror, solve_lower_t_right,
    transpose_into, zero_block, zero_rows,
};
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
    /// The IMU noise, pixel noise, mature-landmark gate and initial uncertainty, as the ESKF's,
    /// except the pixel noise: default 0.7 px (the ESKF's 1 px before the slam-7 session).
    /// Chosen on the tuning flights 1001–1010 (30 s, MSCKF-EKF position RMSE mean ± sd,
    /// `VIO_MSCKF_PX=σ cargo run --release --example vio_eval -- --tuning --only msckf`):
    /// 0.5 px 7.86 ± 2.65 cm, 0.6 px 7.43 ± 2.54, **0.7 px 6.91 ± 2.23**, 0.8 px
    /// 7.10 ± 2.21, 1 px 7.54 ± 1.69, 1.2 px 8.39 ± 2.06 (the simulator's tracks have 0.5 px
    /// noise and 1 % outliers, which the χ² gates only partly remove).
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
    /// Before a feature is used, an observation whose reprojection error from the point
    /// triangulated over all of them exceeds this on either axis (pixels) is removed — the
    /// worst one first, the point triangulated again after each removal, at most
    /// [`MAX_OUTLIER_REMOVALS`] per feature and never below `min_observations`. Without it, one
    /// tracker jump in a track decides the fate of the whole track: the feature's χ² test
    /// rejects every observation of it, or, if the test passes, the jump bends the update.
    /// With the simulator's tracks (1 % of updates jump by up to ± 10 px) that was about one
    /// feature in six (seed 1001: 201 of 1 216 features gated, 3 of 1 274 with it).
    /// `f64::INFINITY` switches it off. Default 4 px (about 6 σ of the 0.7 px noise), chosen
    /// on the tuning flights 1001–1010 (30 s, MSCKF-EKF position RMSE mean ± sd,
    /// `VIO_MSCKF_OUTLIER_PX=x cargo run --release --example vio_eval -- --tuning --only
    /// msckf`): off 6.91 ± 2.23 cm, 2 px 6.74 ± 1.74, 3 px 6.77 ± 1.95, **4 px 6.55 ± 1.86**,
    /// 5 px 6.63 ± 2.01 (the PF N = 64 with its shared part at 4 px: 6.63 ± 2.38, off
    /// 7.43 ± 2.97). The flight-to-flight spread is larger than these differences, and on the
    /// evaluation seeds the MSCKF-EKF went from 7.31 to 7.54 cm (the PF N = 64 from 7.69 to
    /// 7.47); what is consistent is the gated count, and that is why it is the default.
    pub feature_outlier_px: f64,
    /// Also use the shared map's mature landmarks as the ESKF does (fixed points at the map's
    /// estimate with its covariance). Default `false`: their errors are correlated with the
    /// poses that built them, which no state holds, and they made the filter overconfident —
    /// tuning flights 1001–1010, 30 s, window 10 × 3: 44.9 ± 23.5 cm, 4.19°, position NEES
    /// 3·10⁴ with them, 14.8 ± 4.7 cm, 1.26°, NEES 1.2 without (`VIO_MSCKF_MATURE=1 cargo run --release
    /// --example vio_eval -- --tuning --only msckf`, seeds 1001–1010). Without them the filter
    /// is visual-inertial odometry unless it keeps SLAM features (`slam_features`, the default),
    /// whose cross-covariances are in its state: then a revisited landmark pulls drift back.
    pub use_mature: bool,
    /// SLAM features held in the state (`L`, Li & Mourikis' hybrid MSCKF/EKF-SLAM; see the
    /// [module docs](self), "SLAM features"). Default 30 (chosen on the tuning flights; the
    /// figures are in the module docs). `0` switches them off: the filter is then the
    /// visual-inertial odometry it was before (a revisited corner does not pull drift back).
    pub slam_features: usize,
    /// A feature is made a SLAM feature only if it has at least this many observations
    /// (clones) when it is used.
    pub slam_min_observations: usize,
    /// A SLAM feature is marginalised after this many consecutive observations rejected by
    /// its gate (a wrong re-identification, or a point that moved).
    pub slam_max_misses: u32,
    /// A feature is made a SLAM feature only if its initial standard deviation along the
    /// ray from its last camera is at most this fraction of its distance (its linearisation
    /// in world coordinates is then good).
    pub slam_max_relative_sigma: f64,
    /// Evaluate the Jacobians of a SLAM feature's observations at the point's first estimate
    /// (its mean at initialisation) instead of its current one: the first-estimates Jacobian
    /// EKF of Huang, Mourikis & Roumeliotis ("Observability-based rules for designing
    /// consistent EKF SLAM estimators", IJRR 2010), here for the point only (the pose part is
    /// at the current estimate, as the MSCKF's). Re-linearising at every update makes the
    /// linearised system observe directions the real one cannot (yaw about gravity, global
    /// position), so the filter gains spurious information there and locks its errors in.
    /// Default `true`: tuning flights 1001–1010, MSCKF-EKF, 9.02 ± 1.79 cm and 1.25° without,
    /// 7.54 ± 1.69 cm and 0.59° with (see the [module docs](self)).
    pub slam_first_estimates: bool,
    /// SLAM slots reserved for **kept** points (`K < slam_features`; `0`: none, every point
    /// is marginalised least-recently-seen first). A point that must make room but has at
    /// least `slam_keep_min_updates` applied observations is kept instead (flagged, while
    /// fewer than `K` are), and a kept point is marginalised only after `slam_keep_frames`
    /// measurement frames without an observation, or by its gate (`slam_max_misses`). With
    /// least-recently-seen marginalisation alone, a point leaves the state within about a
    /// second of its last sighting (the tuning flights initialise ~40 points a second), so
    /// no point is ever observed again after a longer absence: the SLAM features are long
    /// tracks, not loop closures. Kept points stay through the loop, and a corner that comes
    /// back — re-identified by the shared map — corrects the drift accumulated meanwhile.
    pub slam_keepers: usize,
    /// See `slam_keepers`.
    pub slam_keep_min_updates: u32,
    /// See `slam_keepers`.
    pub slam_keep_frames: u64,
    /// The IMU transition at first estimates (Huang, Mourikis & Roumeliotis 2010, the
    /// closed form of OpenVINS' FEJ propagation): each step's `Φ` from its start state and
    /// its propagated end state, `Φ_θθ = R₁ᵀ R₀`, `Φ_vθ = −⌊v₁ − v₀ − g Δt⌋ R₀`,
    /// `Φ_pθ = −⌊p₁ − p₀ − v₀ Δt − ½ g Δt²⌋ R₀`, where the start of the first step after an
    /// update is the state **before** that update (its first estimate), while the end is
    /// propagated from the corrected one. Then `Φ` maps the unobservable directions of the
    /// linearised system (global position, yaw about gravity) at the prior onto those at the
    /// next prior, and the filter gains no spurious information along them; without it (the
    /// per-step `Φ` at the corrected state) it does, which long-lived SLAM points expose.
    pub imu_first_estimates: bool,
}

impl Default for MsckfParams {
    fn default() -> Self {
        MsckfParams {
            ekf: EkfParams {
                pixel_sigma: 0.7,
                ..EkfParams::default()
            },
            window: 30,
            clone_every: 3,
            min_observations: 3,
            max_features: 256,
            gate_probability: 0.99,
            min_depth: 0.2,
            max_depth: 40.0,
            triangulation_px: 3.0,
            feature_outlier_px: 4.0,
            use_mature: false,
            slam_features: 30,
            slam_min_observations: 10,
            slam_max_misses: 3,
            slam_max_relative_sigma: 0.5,
            slam_first_estimates: true,
            slam_keepers: 0,
            slam_keep_min_updates: 5,
            slam_keep_frames: 3000,
            imu_first_estimates: false,
        }
    }
}

impl MsckfParams {
    /// The parameters for tracks from the event front end (FA-Harris corners → paper 002's
    /// tracker, `estimate::events`): the default with the ESKF's 1 px pixel noise instead of
    /// 0.7 px. The corners of the event tracker sit on the pixel grid of the surface of active
    /// events and jitter more than the simulator's feature-level tracks (0.5 px), so the
    /// smaller noise chosen on those over-weights them. Chosen on the tuning flights
    /// 1001–1010 (30 s, `VIO_MSCKF_PX=σ cargo run --release --example vio_eval --
    /// --from-events --tuning --only 64,msckf`, position RMSE mean ± sd, PF N = 64 /
    /// MSCKF-EKF): 0.7 px 29.25 ± 13.55 / 30.80 ± 9.52 cm, **1 px 20.75 ± 7.69 / 25.53 ±
    /// 10.54**, 1.5 px 25.95 ± 13.47 / 30.45 ± 11.74, 2 px 33.91 ± 33.35 / 35.41 ± 34.99.
    pub fn for_event_tracks() -> Self {
        MsckfParams {
            ekf: EkfParams::default(),
            ..MsckfParams::default()
        }
    }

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
        if self.feature_outlier_px.is_nan() || self.feature_outlier_px <= 0.0 {
            return err(
                "feature_outlier_px",
                self.feature_outlier_px,
                "> 0 (or infinite: off)",
            );
        }
        if self.slam_features > 128 {
            return err("slam_features", self.slam_features as f64, "in 0..=128");
        }
        if self.slam_features > 0
            && (self.slam_min_observations < self.min_observations.max(3)
                || self.slam_min_observations > self.window)
        {
            return err(
                "slam_min_observations",
                self.slam_min_observations as f64,
                "in max(3, min_observations)..=window",
            );
        }
        if self.slam_max_relative_sigma.is_nan() || self.slam_max_relative_sigma <= 0.0 {
            return err(
                "slam_max_relative_sigma",
                self.slam_max_relative_sigma,
                "> 0",
            );
        }
        if self.slam_max_misses == 0 {
            return err("slam_max_misses", 0.0, "> 0");
        }
        if self.slam_keepers > 0 && self.slam_keepers >= self.slam_features {
            return err(
                "slam_keepers",
                self.slam_keepers as f64,
                "0, or less than slam_features",
            );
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
    /// Feature observations removed as outliers before the feature was used
    /// ([`MsckfParams::feature_outlier_px`]).
    pub outliers_removed: u64,
    /// Batched feature updates (at most one per frame, plus one before a clone slot with
    /// pending features is reused).
    pub batches: u64,
    /// Projected measurement rows of the used features (`Σ 2m − 3`).
    pub rows: u64,
    /// State columns of the batched updates (`Σ` involved columns: clone blocks, the pose
    /// and SLAM features).
    pub columns: u64,
    /// SLAM features initialised into the state.
    pub slam_initialised: u64,
    /// SLAM feature observations applied (EKF-SLAM updates).
    pub slam_updates: u64,
    /// SLAM feature observations rejected by the χ² gate.
    pub slam_gated: u64,
    /// SLAM features marginalised (to make room, or after `slam_max_misses` gated
    /// observations).
    pub slam_marginalised: u64,
    /// SLAM feature observations applied after the point had not been observed for at least
    /// [`REVISIT_FRAMES`] measurement frames: the loop closures (a corner that came back,
    /// re-identified by the shared map), as opposed to the updates of a continuing track.
    pub slam_revisits: u64,
}

/// Observations removed from one feature as outliers at most
/// ([`MsckfParams::feature_outlier_px`]).
pub const MAX_OUTLIER_REMOVALS: usize = 3;

/// A SLAM observation after this many measurement frames without one (1 s at the
/// simulator's 100 Hz frames) counts as a revisit ([`MsckfStats::slam_revisits`]).
pub const REVISIT_FRAMES: u64 = 100;

/// A SLAM feature: a landmark of the shared map (by slot and serial, which the map keeps
/// through a re-identification under a new track id) with its world position in the state.
#[derive(Clone, Copy, Debug)]
struct SlamFeature {
    key: (u32, u32),
    world: Vector3<f64>,
    /// The point's first estimate (its mean at initialisation): where its Jacobians are
    /// evaluated with [`MsckfParams::slam_first_estimates`].
    first: Vector3<f64>,
    /// Measurement frame of the last observation (applied or gated).
    seen: u64,
    /// Consecutive gated observations.
    misses: u32,
    /// Applied observations.
    updates: u32,
    /// Kept through absences ([`MsckfParams::slam_keepers`]).
    keeper: bool,
    active: bool,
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
    /// SLAM feature slots (`L`); slot `s` is state `slam_offset + 3s ..+ 3`.
    slam: Vec<SlamFeature>,
    /// `(key, slot)` of the active SLAM features, sorted: [`Self::slam_of`]'s index, kept in
    /// step with `slam` (capacity `L` reserved at construction, so no allocation per update).
    slam_index: Vec<((u32, u32), usize)>,
    slam_offset: usize,
    /// Observation lists of used features, kept for new ones (no allocation after warm-up).
    spare: Vec<Vec<FeatureObs>>,
    /// Features to use at the end of the frame (one batched update).
    pending: Vec<Feature>,
    /// The IMU transition accumulated since the last update, not yet applied to the
    /// cross-covariance of the 15-state with the clones (`P_IC ← Φ P_IC` once per frame).
    phi: M15,
    phi_pending: bool,
    /// The nominal state before the last update (the first estimate of the next step's
    /// start, [`MsckfParams::imu_first_estimates`]), while no step has used it.
    prior: Option<NavState>,
    /// `P` was written by an update that is symmetric only up to rounding (symmetrised at
    /// the end of the frame).
    asymmetric: bool,
    work: Work,
    stats: MsckfStats,
}

/// Preallocated workspace of the batched feature update (sized at construction: `W` clone
/// slots, `L` SLAM features, `d = 15 + 6W + 3L`, at most `R = 6W + 2L` stacked rows per
/// batch).
#[derive(Clone, Debug, Default)]
struct Work {
    /// The batch: stacked rows `H₀` (R × d, columns are state indices), `r₀`, their count,
    /// and which state columns they touch.
    hb: DMatrix<f64>,
    rb: DVector<f64>,
    rows: usize,
    involved: Vec<bool>,
    /// The sparsity of `H₀`: blocks of consecutive rows that are zero outside one range of
    /// state columns (a feature's run of clones, a SLAM point's three columns, the pose
    /// columns of the SLAM rows). Every non-zero of `H₀` lies in exactly one block.
    blocks: Vec<RowBlock>,
    /// The batch's features in factored form, `H₀ = Q⊥ᵀ H_x` (`H_x` block-diagonal: clone
    /// `k`'s 2 × 6 Jacobian; `Q⊥ᵀ` three Householder reflections), for `H₀ P = Q⊥ᵀ (H_x P)`
    /// at `O(m d)` instead of the `O(m² d)` of the dense rows: per feature its first row,
    /// observation count and offsets into `fj`/`fslots` (clone Jacobians and slots) and
    /// `fv` (reflection vectors, `2m` each, zero above their first row) with their scales.
    factored: Vec<Factored>,
    fj: Vec<SMatrix<f64, 2, 6>>,
    fslots: Vec<usize>,
    fv: Vec<f64>,
    /// This feature's reflections (2W × 3, column `k` from row `k` on) and scales (`2/vᵀv`,
    /// zero for a skipped one).
    refl: DMatrix<f64>,
    rscale: [f64; 3],
    /// d × (2W + 1): `(H_x P)ᵀ` of one feature, reflected, and a column of scratch.
    gx: DMatrix<f64>,
    /// `H₀ᵀ` on the blocks (d × R; only the blocks' entries are meaningful); `Y = P H₀ᵀ`
    /// then `Z = Y L⁻ᵀ` in its place (d × R); `S` then its Cholesky factor `L` (R × R),
    /// `Lᵀ` (R × R); Z packed in 8-row panels (`8 R ⌈d/8⌉`, `dense::Lhs::Panels`); a vector
    /// (R).
    ht: DMatrix<f64>,
    y: DMatrix<f64>,
    s: DMatrix<f64>,
    lit: DMatrix<f64>,
    zp: Vec<f64>,
    v: DVector<f64>,
    /// Per feature (up to W observations): cameras, slots, Jacobians, residuals, `T` (2W × 2W)
    /// and its right-hand sides `[r | H_f]` (2W × 4), `[H_f | H_x | r]` (2W × (6W + 4)) and a
    /// Householder vector.
    cams: Vec<(Matrix3<f64>, Vector3<f64>)>,
    slots: Vec<usize>,
    jx: Vec<SMatrix<f64, 2, 6>>,
    hf: Vec<Matrix2x3<f64>>,
    res: Vec<nalgebra::Vector2<f64>>,
    t: DMatrix<f64>,
    rhs: DMatrix<f64>,
    hl: DMatrix<f64>,
    hv: Vec<f64>,
    /// 15 × 6W: `Φ P_IC`; 6 × d: the rows of a new clone.
    pic: DMatrix<f64>,
    aug: DMatrix<f64>,
    /// d × 3: `Bᵀ = (H_x1 P_{c,:})ᵀ` of a SLAM feature's initialisation.
    brow: DMatrix<f64>,
    /// 6W × 3: `H_x1ᵀ` of a SLAM feature's initialisation (local clone columns).
    gt: DMatrix<f64>,
    /// Panel scratch of the products (16 × max(d, R): an 8-row panel of A and 8 padded
    /// columns of B).
    pack: Vec<f64>,
}

/// A feature's rows in the batch in factored form: rows `r0..r0 + 2m − 3`, `m`
/// observations, clone Jacobians and slots from `fj[j0..]`/`fslots[j0..]`, reflection
/// vectors from `fv[v0..]` (three of `2m`), their scales.
#[derive(Clone, Copy, Debug)]
struct Factored {
    r0: usize,
    m: usize,
    j0: usize,
    v0: usize,
    scale: [f64; 3],
}

/// Rows `r0..r1` of the batch `H₀` are zero outside state columns `a..b`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct RowBlock {
    r0: usize,
    r1: usize,
    a: usize,
    b: usize,
    /// The rows are a feature's in `Work::factored` (their `H₀ P` is computed from the
    /// factors, not from this block).
    factored: bool,
}

impl Work {
    /// Records that rows `r0..r1` of the batch have their non-zeros in state columns `a..b`;
    /// extends an earlier block of the same columns that ends at `r0` (the SLAM rows' pose
    /// columns: one block for all of a frame's points).
    fn push_block(&mut self, r0: usize, r1: usize, a: usize, b: usize) {
        if let Some(blk) = self
            .blocks
            .iter_mut()
            .rev()
            .find(|x| x.r1 == r0 && x.a == a && x.b == b && !x.factored)
        {
            blk.r1 = r1;
            return;
        }
        self.blocks.push(RowBlock {
            r0,
            r1,
            a,
            b,
            factored: false,
        });
    }

    /// Records the feature whose `2m − 3` rows start at `r0` in factored form (from `jx`,
    /// `slots`, `refl`, `rscale`) and marks its blocks (the last pushed, from `r0`) factored.
    fn push_factored(&mut self, r0: usize, m: usize) {
        let n = 2 * m;
        let (j0, v0) = (self.fj.len(), self.fv.len());
        self.fj.extend_from_slice(&self.jx[..m]);
        self.fslots.extend_from_slice(&self.slots[..m]);
        let rl = self.refl.nrows();
        for k in 0..3 {
            let col = &self.refl.as_slice()[k * rl..k * rl + n];
            self.fv.extend(
                col.iter()
                    .enumerate()
                    .map(|(i, &x)| if i < k { 0.0 } else { x }),
            );
        }
        self.factored.push(Factored {
            r0,
            m,
            j0,
            v0,
            scale: self.rscale,
        });
        for blk in self.blocks.iter_mut().rev() {
            if blk.r0 != r0 {
                break;
            }
            blk.factored = true;
        }
    }

    fn new(window: usize, slam: usize) -> Self {
        let c = 6 * window;
        let d = 15 + c + 3 * slam;
        let r = c + 2 * slam;
        Work {
            hb: DMatrix::zeros(r, d),
            rb: DVector::zeros(r),
            rows: 0,
            involved: alloc::vec![false; d],
            // At most two blocks per row: a feature of m ≥ 2 observations has 2m − 3 rows
            // and at most m runs of clones (two for m = 2: one row), a SLAM point two rows
            // and two blocks.
            blocks: Vec::with_capacity(2 * r),
            // A feature has at least one row and m ≤ 2m − 3 + 1 observations.
            factored: Vec::with_capacity(r),
            fj: Vec::with_capacity(2 * r),
            fslots: Vec::with_capacity(2 * r),
            fv: Vec::with_capacity(12 * r),
            refl: DMatrix::zeros(2 * window, 3),
            rscale: [0.0; 3],
            gx: DMatrix::zeros(d, 2 * window + 1),
            ht: DMatrix::zeros(d, r),
            y: DMatrix::zeros(d, r),
            s: DMatrix::zeros(r, r),
            lit: DMatrix::zeros(r, r),
            zp: alloc::vec![0.0; 8 * r * d.div_ceil(8)],
            v: DVector::zeros(r),
            cams: Vec::with_capacity(window),
            slots: Vec::with_capacity(window),
            jx: alloc::vec![SMatrix::zeros(); window],
            hf: alloc::vec![Matrix2x3::zeros(); window],
            res: alloc::vec![nalgebra::Vector2::zeros(); window],
            t: DMatrix::zeros(2 * window, 2 * window),
            rhs: DMatrix::zeros(2 * window, 4),
            hl: DMatrix::zeros(2 * window, 6 * window + 4),
            hv: alloc::vec![0.0; 2 * window],
            pic: DMatrix::zeros(15, d - 15),
            aug: DMatrix::zeros(6, d),
            brow: DMatrix::zeros(d, 3),
            gt: DMatrix::zeros(6 * window, 3),
            pack: alloc::vec![0.0; 16 * d.max(r)],
        }
    }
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
        let slam_offset = 15 + 6 * params.window;
        let d = slam_offset + 3 * params.slam_features;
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
            slam: alloc::vec![
                SlamFeature {
                    key: (0, 0),
                    world: Vector3::zeros(),
                    first: Vector3::zeros(),
                    seen: 0,
                    misses: 0,
                    updates: 0,
                    keeper: false,
                    active: false,
                };
                params.slam_features
            ],
            slam_index: Vec::with_capacity(params.slam_features),
            slam_offset,
            spare: (0..params.max_features)
                .map(|_| Vec::with_capacity(params.window))
                .collect(),
            pending: Vec::with_capacity(params.max_features),
            phi: M15::identity(),
            phi_pending: false,
            prior: None,
            asymmetric: false,
            work: Work::new(params.window, params.slam_features),
            stats: MsckfStats::default(),
        };
        f.reset(&NavState::default());
        Ok(f)
    }

    /// Update counts.
    pub fn stats(&self) -> MsckfStats {
        self.stats
    }

    /// The full error covariance (15 + 6 · `window`). Between measurement updates the
    /// cross-covariance of the 15-state with the clones lags the IMU propagation (it is
    /// brought up to date, `P_IC ← Φ P_IC` with the accumulated transition, at each update);
    /// the 15 × 15 block and the clone block are always current.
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
                    self.pending.push(f);
                }
            }
            self.flush();
        }
        let d = self.p.nrows();
        let o = 15 + 6 * slot;
        zero_rows::<6>(&mut self.p, o, 0, d);
        zero_block(&mut self.p, (0, o), (d, 6));
        let rows = &mut self.work.aug;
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
        set_rows_and_mirror(self.p.as_mut_slice(), d, (o, 0), 6, rows.as_slice());
        self.clones[slot] = CloneSlot {
            r: self.x.q.to_rotation_matrix().into_inner(),
            p: self.x.p,
            serial,
            active: true,
        };
        serial
    }

    /// Brings the cross-covariance of the 15-state with the clones up to date with the IMU
    /// transition accumulated since the last update.
    fn apply_phi(&mut self) {
        if !self.phi_pending {
            return;
        }
        self.phi_pending = false;
        let d = self.p.ncols();
        let c = d - 15;
        let Work { pic, pack, .. } = &mut self.work;
        pic.as_mut_slice().fill(0.0);
        gemm_acc(GemmOperands {
            m: 15,
            n: c,
            k: 15,
            alpha: 1.0,
            a: Lhs::Block(self.phi.as_slice(), Block { offset: 0, ld: 15 }),
            b: self.p.as_slice(),
            bb: Block {
                offset: 15 * d,
                ld: d,
            },
            c: pic.as_mut_slice(),
            cb: Block { offset: 0, ld: 15 },
            pack,
        });
        // Rows 0..15 of columns 15.., and their mirror image.
        set_rows_and_mirror(self.p.as_mut_slice(), d, (0, 15), 15, pic.as_slice());
        self.phi = M15::identity();
    }

    fn clone_of(&self, serial: u64) -> Option<(usize, &CloneSlot)> {
        let slot = (serial % self.params.window as u64) as usize;
        let c = &self.clones[slot];
        (c.active && c.serial == serial).then_some((slot, c))
    }

    /// The point triangulated over `cams` (see [`Msckf::triangulate_point`]) if its RMS
    /// reprojection error is at most `triangulation_px`.
    fn triangulate(
        &self,
        cams: &[(Matrix3<f64>, Vector3<f64>)],
        f: &Feature,
    ) -> Option<Vector3<f64>> {
        self.triangulate_point(cams, f)
            .filter(|&(_, rms_px)| rms_px <= self.params.triangulation_px)
            .map(|(x, _)| x)
    }

    /// Gauss–Newton in anchored inverse depth: the point in the world and its RMS
    /// reprojection error (pixels), or `None` if it is behind a camera or outside
    /// `[min_depth, max_depth]`.
    fn triangulate_point(
        &self,
        cams: &[(Matrix3<f64>, Vector3<f64>)],
        f: &Feature,
    ) -> Option<(Vector3<f64>, f64)> {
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
        if !(x.z > 0.0 && depth >= self.params.min_depth && depth <= self.params.max_depth) {
            return None;
        }
        Some((pa + ra * Vector3::new(x.x, x.y, 1.0) * depth, rms_px))
    }

    /// Removes the observations of `f` that its triangulated point does not explain (see
    /// [`MsckfParams::feature_outlier_px`]). Allocation-free (`Vec::remove` shifts in place).
    /// Returns the triangulation (point, RMS pixels) of the observations that remain when it
    /// was the last one computed, so that [`Msckf::feature_rows`] need not repeat it.
    fn remove_outliers(&mut self, f: &mut Feature, ws: &mut Work) -> Option<(Vector3<f64>, f64)> {
        let limit = self.params.feature_outlier_px;
        if !limit.is_finite() {
            return None;
        }
        let focal = self.camera.focal();
        for _ in 0..MAX_OUTLIER_REMOVALS {
            if f.obs.len() <= self.params.min_observations {
                return None;
            }
            ws.cams.clear();
            for o in &f.obs {
                let (_, c) = self.clone_of(o.clone)?;
                ws.cams.push((c.r * o.rel_r, c.p + c.r * o.rel_p));
            }
            let (world, rms_px) = self.triangulate_point(&ws.cams, f)?;
            let mut worst = (limit, None);
            for (k, ((r, p), o)) in ws.cams.iter().zip(&f.obs).enumerate() {
                let xc = r.transpose() * (world - p);
                let (du, dv) = (o.uv.0 - xc.x / xc.z, o.uv.1 - xc.y / xc.z);
                let e = du.abs().max(dv.abs()) * focal;
                if e > worst.0 {
                    worst = (e, Some(k));
                }
            }
            let Some(k) = worst.1 else {
                return Some((world, rms_px));
            };
            f.obs.remove(k);
            self.stats.outliers_removed += 1;
        }
        None
    }

    /// Uses the pending features (one batched update) and recycles their observation lists.
    fn flush(&mut self) {
        if self.pending.is_empty() && self.work.rows == 0 {
            return;
        }
        self.apply_phi();
        let mut ws = core::mem::take(&mut self.work);
        let mut pending = core::mem::take(&mut self.pending);
        for mut f in pending.drain(..) {
            let triangulated = self.remove_outliers(&mut f, &mut ws);
            self.feature_rows(&f, &mut ws, triangulated);
            f.obs.clear();
            self.spare.push(core::mem::take(&mut f.obs));
        }
        self.pending = pending;
        self.apply_rows(&mut ws);
        self.work = ws;
    }

    /// The multi-state constraint of one feature (see the [module docs](self)), gated and
    /// appended to the batch (`ws.hb, ws.rb`); `false` if it was not used.
    ///
    /// With the stacked residual `r = H_x δx + H_f δX + n` (`H_x` block-sparse: observation
    /// `k` touches only its clone's six columns, `J_k`) and `Q⊥` an orthonormal basis of the
    /// left null space of `H_f`, the projected constraint is `r₀ = Q⊥ᵀ r = H₀ δx + n₀`. Its
    /// gate statistic
    /// `r₀ᵀ (H₀ P H₀ᵀ + σ² I)⁻¹ r₀` equals `rᵀ T⁻¹ r − bᵀ (H_fᵀ T⁻¹ H_f)⁻¹ b`,
    /// `T = H_x P H_xᵀ + σ² I` (2m × 2m, from the 6 × 6 clone blocks of `P`),
    /// `b = H_fᵀ T⁻¹ r` — the same test as on the projected rows, at the cost of the
    /// feature's own blocks.
    ///
    /// `triangulated`: the point and RMS of `f`'s observations if already computed (by
    /// [`Msckf::remove_outliers`]), else `None` (triangulated here).
    fn feature_rows(
        &mut self,
        f: &Feature,
        ws: &mut Work,
        triangulated: Option<(Vector3<f64>, f64)>,
    ) -> bool {
        let m = f.obs.len();
        ws.cams.clear();
        ws.slots.clear();
        for o in &f.obs {
            let Some((slot, c)) = self.clone_of(o.clone) else {
                self.stats.features_dropped += 1;
                return false;
            };
            ws.cams.push((c.r * o.rel_r, c.p + c.r * o.rel_p));
            ws.slots.push(slot);
        }
        if m < self.params.min_observations || m > ws.jx.len() {
            self.stats.features_dropped += 1;
            return false;
        }
        let world = match triangulated {
            Some((world, rms_px)) => (rms_px <= self.params.triangulation_px).then_some(world),
            None => self.triangulate(&ws.cams, f),
        };
        let Some(world) = world else {
            self.stats.features_dropped += 1;
            return false;
        };
        let focal = self.camera.focal();
        // Jacobians and residuals (pixels), the residual against this frame's correction.
        for (k, o) in f.obs.iter().enumerate() {
            let slot = ws.slots[k];
            let c = &self.clones[slot];
            let r_t = c.r.transpose();
            let y = r_t * (world - c.p);
            let xc = o.rel_r.tr_mul(&(y - o.rel_p));
            if xc.z < 0.05 {
                self.stats.features_dropped += 1;
                return false;
            }
            let iz = 1.0 / xc.z;
            let (u, v) = (xc.x * iz, xc.y * iz);
            let jp = Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal;
            let drt = o.rel_r.transpose();
            let hf = jp * drt * r_t;
            let mut j = SMatrix::<f64, 2, 6>::zeros();
            j.fixed_view_mut::<2, 3>(0, 0).copy_from(&(-hf));
            j.fixed_view_mut::<2, 3>(0, 3)
                .copy_from(&(jp * drt * y.cross_matrix()));
            let o6 = 15 + 6 * slot;
            let dxs = nalgebra::Vector6::from_iterator((0..6).map(|i| self.dx[o6 + i]));
            ws.res[k] =
                nalgebra::Vector2::new((o.uv.0 - u) * focal, (o.uv.1 - v) * focal) - j * dxs;
            ws.jx[k] = j;
            ws.hf[k] = hf;
        }
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        // T = H_x P H_xᵀ + σ² I from the clone blocks.
        let n = 2 * m;
        for l in 0..m {
            let ol = 15 + 6 * ws.slots[l];
            for k in 0..=l {
                let ok = 15 + 6 * ws.slots[k];
                // Column by column (a fixed-length copy; `fixed_view().into_owned()` went
                // element by element and was a third of this function's time).
                let mut pkl = Matrix6::<f64>::zeros();
                let (ps, pd) = (self.p.as_slice(), self.p.nrows());
                for b in 0..6 {
                    let o = (ol + b) * pd + ok;
                    pkl.as_mut_slice()[6 * b..6 * b + 6].copy_from_slice(&ps[o..o + 6]);
                }
                let tkl = ws.jx[k] * pkl * ws.jx[l].transpose();
                for a in 0..2 {
                    for b in 0..2 {
                        ws.t[(2 * k + a, 2 * l + b)] = tkl[(a, b)];
                        ws.t[(2 * l + b, 2 * k + a)] = tkl[(a, b)];
                    }
                }
            }
        }
        for i in 0..n {
            ws.t[(i, i)] += sig2;
        }
        if !cholesky_in_place(&mut ws.t, n, 1e-14, false) {
            self.stats.features_dropped += 1;
            return false;
        }
        // Right-hand sides [r | H_f] → T⁻¹ [r | H_f].
        for k in 0..m {
            for a in 0..2 {
                ws.rhs[(2 * k + a, 0)] = ws.res[k][a];
                for b in 0..3 {
                    ws.rhs[(2 * k + a, 1 + b)] = ws.hf[k][(a, b)];
                }
            }
        }
        let rows = ws.rhs.nrows();
        for col in 0..4 {
            let b = &mut ws.rhs.as_mut_slice()[col * rows..col * rows + n];
            forward_solve(&ws.t, n, b);
            backward_solve(&ws.t, n, b);
        }
        // d² = rᵀ T⁻¹ r − bᵀ E⁻¹ b, b = H_fᵀ T⁻¹ r, E = H_fᵀ T⁻¹ H_f.
        let mut rtr = 0.0;
        let mut b = Vector3::zeros();
        let mut e = Matrix3::zeros();
        for k in 0..m {
            for a in 0..2 {
                let i = 2 * k + a;
                rtr += ws.res[k][a] * ws.rhs[(i, 0)];
                for p in 0..3 {
                    let h = ws.hf[k][(a, p)];
                    b[p] += h * ws.rhs[(i, 0)];
                    for q in 0..3 {
                        e[(p, q)] += h * ws.rhs[(i, 1 + q)];
                    }
                }
            }
        }
        let Some(e_inv) = ((e + e.transpose()) * 0.5).try_inverse() else {
            self.stats.features_dropped += 1;
            return false;
        };
        let d2 = rtr - b.dot(&(e_inv * b));
        if d2.is_nan() || d2 > chi2_quantile(n - 3, self.params.gate_probability) {
            self.stats.features_gated += 1;
            return false;
        }
        // The left null space of H_f: three Householder reflections on [H_f | H_x | r]
        // (local columns: observation k's clone at 3 + 6k); rows 3.. are [0 | H₀ | r₀].
        let cols = 3 + 6 * m + 1;
        let hl = &mut ws.hl;
        zero_block(hl, (0, 0), (n, cols));
        for k in 0..m {
            for a in 0..2 {
                let i = 2 * k + a;
                for b in 0..3 {
                    hl[(i, b)] = ws.hf[k][(a, b)];
                }
                for b in 0..6 {
                    hl[(i, 3 + 6 * k + b)] = ws.jx[k][(a, b)];
                }
                hl[(i, cols - 1)] = ws.res[k][a];
            }
        }
        let hrows = hl.nrows();
        ws.rscale = [0.0; 3];
        for k in 0..3 {
            let data = hl.as_mut_slice();
            let colk = &data[k * hrows + k..k * hrows + n];
            let norm = libm::sqrt(colk.iter().map(|x| x * x).sum::<f64>());
            if norm < 1e-12 {
                continue;
            }
            let alpha = if colk[0] > 0.0 { -norm } else { norm };
            // v = x − α e₁ (in the workspace column), H ← (I − 2 v vᵀ / vᵀv) H.
            let v = &mut ws.hv[..n - k];
            v.copy_from_slice(colk);
            v[0] -= alpha;
            let vv: f64 = v.iter().map(|x| x * x).sum();
            if vv < 1e-24 {
                continue;
            }
            let scale = 2.0 / vv;
            // Kept for the batch's `H₀ P = Q⊥ᵀ (H_x P)` (`apply_rows`).
            let rl = ws.refl.nrows();
            ws.refl.as_mut_slice()[k * rl + k..k * rl + n].copy_from_slice(v);
            ws.rscale[k] = scale;
            // Four columns at a time: four independent dot products (each summed in order, as
            // one at a time: the same bits), so the additions' latency overlaps.
            let mut j = k;
            while j < cols {
                let nb = (cols - j).min(4);
                let mut dots = [0.0f64; 4];
                if nb == 4 {
                    let col = |q: usize| &data[(j + q) * hrows + k..(j + q) * hrows + n];
                    let mut acc = [-0.0f64; 4];
                    for ((((&vt, &x0), &x1), &x2), &x3) in
                        v.iter().zip(col(0)).zip(col(1)).zip(col(2)).zip(col(3))
                    {
                        acc[0] += x0 * vt;
                        acc[1] += x1 * vt;
                        acc[2] += x2 * vt;
                        acc[3] += x3 * vt;
                    }
                    dots = acc;
                } else {
                    for (q, dot) in dots.iter_mut().enumerate().take(nb) {
                        let cj = &data[(j + q) * hrows + k..(j + q) * hrows + n];
                        *dot = cj.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
                    }
                }
                for (q, &dot) in dots.iter().enumerate().take(nb) {
                    if dot == 0.0 {
                        continue;
                    }
                    let f = dot * scale;
                    let cj = &mut data[(j + q) * hrows + k..(j + q) * hrows + n];
                    for (a, b) in cj.iter_mut().zip(v.iter()) {
                        *a -= f * b;
                    }
                }
                j += nb;
            }
        }
        // A long track becomes a SLAM feature: its first three rows initialise the point.
        if m >= self.params.slam_min_observations && self.params.slam_features > 0 {
            self.initialise_slam(f.key, world, m, ws);
        }
        // Append the 2m − 3 rows (clone-block columns 15 + 6 · slot) to the batch.
        let n0 = n - 3;
        if ws.rows + n0 > ws.rb.len() {
            self.apply_rows(ws);
        }
        let r0 = ws.rows;
        for k in 0..m {
            let s6 = 15 + 6 * ws.slots[k];
            for b in 0..6 {
                for i in 0..n0 {
                    ws.hb[(r0 + i, s6 + b)] = ws.hl[(3 + i, 3 + 6 * k + b)];
                }
                ws.involved[s6 + b] = true;
            }
        }
        // The rows' blocks: runs of consecutive clone slots (a track's clones are
        // consecutive, so one run, or two where it wraps around the window).
        let mut k0 = 0;
        for k in 1..=m {
            if k == m || ws.slots[k] != ws.slots[k - 1] + 1 {
                let a = 15 + 6 * ws.slots[k0];
                ws.push_block(r0, r0 + n0, a, 15 + 6 * ws.slots[k - 1] + 6);
                k0 = k;
            }
        }
        // Its factors `H₀ = Q⊥ᵀ H_x` (the clone Jacobians and the three reflections).
        ws.push_factored(r0, m);
        for i in 0..n0 {
            ws.rb[r0 + i] = ws.hl[(3 + i, cols - 1)];
        }
        ws.rows += n0;
        self.stats.features += 1;
        self.stats.rows += n0 as u64;
        true
    }

    /// A SLAM slot for a new feature: a free one, else the least recently observed one if it
    /// was not observed in this frame (marginalised to make room); `None` if every feature
    /// was observed in this frame. With [`MsckfParams::slam_keepers`], kept points are not
    /// candidates (a kept point unseen for `slam_keep_frames` is marginalised first), and a
    /// candidate with `slam_keep_min_updates` applied observations is kept instead of
    /// marginalised while fewer than `slam_keepers` are.
    fn slam_slot(&mut self) -> Option<usize> {
        if self.params.slam_keepers > 0 {
            let stale = self.params.slam_keep_frames;
            let frames = self.frames;
            if let Some(s) = self
                .slam
                .iter()
                .position(|f| f.active && f.keeper && frames - f.seen >= stale)
            {
                self.marginalise_slam(s);
            }
        }
        if let Some(s) = self.slam.iter().position(|f| !f.active) {
            return Some(s);
        }
        loop {
            let (s, f) = self
                .slam
                .iter()
                .enumerate()
                .filter(|(_, f)| !f.keeper)
                .min_by_key(|(_, f)| f.seen)?;
            if f.seen >= self.frames {
                return None;
            }
            let kept = self.slam.iter().filter(|f| f.keeper).count();
            if kept < self.params.slam_keepers && f.updates >= self.params.slam_keep_min_updates {
                self.slam[s].keeper = true;
                continue;
            }
            self.marginalise_slam(s);
            return Some(s);
        }
    }

    /// Marginalises SLAM feature `s`: its rows and columns of `P` are dropped (zeroed: the
    /// state keeps its size; the rest of `P` is untouched, which is the marginal of a
    /// Gaussian).
    fn marginalise_slam(&mut self, s: usize) {
        let fo = self.slam_offset + 3 * s;
        let d = self.p.nrows();
        zero_rows::<3>(&mut self.p, fo, 0, d);
        zero_block(&mut self.p, (0, fo), (d, 3));
        self.dx.rows_mut(fo, 3).fill(0.0);
        self.unindex_slam(s);
        self.slam[s].active = false;
        self.slam[s].keeper = false;
        self.stats.slam_marginalised += 1;
    }

    /// Delayed initialisation of SLAM feature `s` from a feature's rows after the three
    /// Householder reflections (Li & Mourikis 2012; OpenVINS' `StateHelper::initialize`):
    /// the first three rows of `ws.hl` are `[R_f | H_x1 | r₁]` (`R_f` upper triangular,
    /// `r₁ = H_x1 δx + R_f δX + n₁`, `n₁ ~ 𝒩(0, σ² I)`, against this frame's correction),
    /// so `δX̂ = R_f⁻¹ r₁`, `P_XX = R_f⁻¹ (H_x1 P H_x1ᵀ + σ² I) R_f⁻ᵀ` and
    /// `P_Xx = −R_f⁻¹ H_x1 P` — the point's Gaussian given the state, with its correlation to
    /// the clones that observed it. The remaining `2m − 3` rows update the augmented state
    /// (they are independent of `δX` and of `n₁`), so the two together are the joint update.
    fn initialise_slam(&mut self, key: (u32, u32), world: Vector3<f64>, m: usize, ws: &mut Work) {
        let hl = &ws.hl;
        let rf = Matrix3::from_fn(|i, j| if j >= i { hl[(i, j)] } else { 0.0 });
        let diag = [rf[(0, 0)].abs(), rf[(1, 1)].abs(), rf[(2, 2)].abs()];
        let (lo, hi) = diag
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        if !(lo > 1e-9 * hi && hi.is_finite()) {
            return;
        }
        let Some(a) = rf.try_inverse() else {
            return;
        };
        let d = self.p.nrows();
        // B = H_x1 P_{c,:} (3 × d), as Bᵀ = P_{:,c} H_x1ᵀ (d × 3) from the columns of `P`
        // at the feature's clones, one product per run of consecutive clone slots.
        let gt = &mut ws.gt;
        for k in 0..6 * m {
            for i in 0..3 {
                gt[(k, i)] = hl[(i, 3 + k)];
            }
        }
        let brow = &mut ws.brow;
        brow.as_mut_slice().fill(0.0);
        let mut k0 = 0;
        for k in 1..=m {
            if k == m || ws.slots[k] != ws.slots[k - 1] + 1 {
                let gr = gt.nrows();
                gemm_acc(GemmOperands {
                    m: d,
                    n: 3,
                    k: 6 * (k - k0),
                    alpha: 1.0,
                    a: Lhs::Block(
                        self.p.as_slice(),
                        Block {
                            offset: (15 + 6 * ws.slots[k0]) * d,
                            ld: d,
                        },
                    ),
                    b: gt.as_slice(),
                    bb: Block {
                        offset: 6 * k0,
                        ld: gr,
                    },
                    c: brow.as_mut_slice(),
                    cb: Block { offset: 0, ld: d },
                    pack: &mut ws.pack,
                });
                k0 = k;
            }
        }
        // M = H_x1 P H_x1ᵀ + σ² I = B H_x1ᵀ (at the clone columns) + σ² I.
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        let mut mm = Matrix3::identity() * sig2;
        for k in 0..m {
            let o = 15 + 6 * ws.slots[k];
            for b in 0..6 {
                for i in 0..3 {
                    for q in 0..3 {
                        mm[(i, q)] += brow[(o + b, i)] * hl[(q, 3 + 6 * k + b)];
                    }
                }
            }
        }
        let pff = a * mm * a.transpose();
        // Gated on the linearisation: the point's standard deviation along the ray from
        // its last camera, relative to its distance.
        let cam = ws.cams[m - 1].1;
        let ray = world - cam;
        let dist = ray.norm();
        let ray = ray / dist;
        let along = libm::sqrt((ray.transpose() * pff * ray)[0].max(0.0));
        if along.is_nan() || along > self.params.slam_max_relative_sigma * dist {
            return;
        }
        let Some(s) = self.slam_slot() else {
            return;
        };
        let fo = self.slam_offset + 3 * s;
        // The evicted feature's columns are zero in `P` now.
        brow.view_mut((fo, 0), (3, 3)).fill(0.0);
        for j in 0..d {
            let v = -(a * Vector3::new(brow[(j, 0)], brow[(j, 1)], brow[(j, 2)]));
            for i in 0..3 {
                self.p[(fo + i, j)] = v[i];
                self.p[(j, fo + i)] = v[i];
            }
        }
        for i in 0..3 {
            for q in 0..3 {
                self.p[(fo + i, fo + q)] = 0.5 * (pff[(i, q)] + pff[(q, i)]);
            }
        }
        let cols = 3 + 6 * m + 1;
        let r1 = Vector3::new(hl[(0, cols - 1)], hl[(1, cols - 1)], hl[(2, cols - 1)]);
        self.dx.rows_mut(fo, 3).copy_from(&(a * r1));
        self.unindex_slam(s);
        let at = self
            .slam_index
            .binary_search(&(key, s))
            .unwrap_or_else(|i| i);
        self.slam_index.insert(at, (key, s));
        self.slam[s] = SlamFeature {
            key,
            world,
            first: world + a * r1,
            seen: self.frames,
            misses: 0,
            updates: 0,
            keeper: false,
            active: true,
        };
        self.stats.slam_initialised += 1;
    }

    /// The EKF-SLAM update of SLAM feature `s` with one observation at this frame: the
    /// reprojection residual (pixels) `r = H_p δp + H_θ δθ + H_X δX + n` at the update-time
    /// pose, gated by `χ²₂(gate_probability)` on `S = H P Hᵀ + σ² I` (9 × 9 of `P`) and
    /// appended to the frame's batch. A revisited corner re-identified by the shared map
    /// keeps its slot, so this is also the loop closure.
    fn slam_rows(&mut self, o: &MatchedObservation, s: usize, ws: &mut Work) {
        let sf = self.slam[s];
        if sf.seen >= self.frames {
            return;
        }
        self.slam[s].seen = self.frames;
        let fo = self.slam_offset + 3 * s;
        let focal = self.camera.focal();
        let r_t = self.x.q.to_rotation_matrix().into_inner().transpose();
        let (y, xc) = observed_point(&r_t, &self.x.p, o, &sf.world);
        if xc.z < 0.05 {
            return;
        }
        let ((u, v), jp) = pinhole(&xc, xc.z, focal);
        let drt = o.rel_r.transpose();
        // The Jacobians at the point's first estimate (FEJ) or at its current one; the
        // residual is always at the current one.
        let (jp_h, y_h) = if self.params.slam_first_estimates {
            let (y, xc) = observed_point(&r_t, &self.x.p, o, &sf.first);
            (pinhole(&xc, xc.z.max(0.05), focal).1, y)
        } else {
            (jp, y)
        };
        let hx = jp_h * drt * r_t;
        let hth = jp_h * drt * y_h.cross_matrix();
        let cols = [0, 1, 2, 6, 7, 8, fo, fo + 1, fo + 2];
        let mut h = SMatrix::<f64, 2, 9>::zeros();
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&(-hx));
        h.fixed_view_mut::<2, 3>(0, 3).copy_from(&hth);
        h.fixed_view_mut::<2, 3>(0, 6).copy_from(&hx);
        let dxs = SMatrix::<f64, 9, 1>::from_fn(|i, _| self.dx[cols[i]]);
        let res = nalgebra::Vector2::new((o.uv.0 - u) * focal, (o.uv.1 - v) * focal) - h * dxs;
        let psub = SMatrix::<f64, 9, 9>::from_fn(|i, j| self.p[(cols[i], cols[j])]);
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        let sm = h * psub * h.transpose() + nalgebra::Matrix2::identity() * sig2;
        let d2 = sm
            .try_inverse()
            .map_or(f64::NAN, |si| (res.transpose() * si * res)[0]);
        let gate = -2.0 * libm::log(1.0 - self.params.gate_probability);
        if d2.is_nan() || d2 > gate {
            self.stats.slam_gated += 1;
            self.slam[s].misses += 1;
            if self.slam[s].misses >= self.params.slam_max_misses {
                self.marginalise_slam(s);
            }
            return;
        }
        self.slam[s].misses = 0;
        self.slam[s].updates += 1;
        if self.frames - sf.seen >= REVISIT_FRAMES {
            self.stats.slam_revisits += 1;
        }
        if ws.rows + 2 > ws.rb.len() {
            self.apply_rows(ws);
        }
        let r0 = ws.rows;
        for (b, &c) in cols.iter().enumerate() {
            ws.hb[(r0, c)] = h[(0, b)];
            ws.hb[(r0 + 1, c)] = h[(1, b)];
            ws.involved[c] = true;
        }
        // The point's own columns, and the pose columns (0..9: δp, δv — zero — and δθ),
        // shared with the frame's other points.
        ws.push_block(r0, r0 + 2, fo, fo + 3);
        ws.push_block(r0, r0 + 2, 0, 9);
        ws.rb[r0] = res[0];
        ws.rb[r0 + 1] = res[1];
        ws.rows += 2;
        self.stats.slam_updates += 1;
    }

    /// The SLAM feature holding the shared map's landmark `key`, if any.
    fn slam_of(&self, key: (u32, u32)) -> Option<usize> {
        // The first entry of `key`: its lowest slot, as a scan of the slots would find.
        let i = self.slam_index.partition_point(|&(k, _)| k < key);
        self.slam_index
            .get(i)
            .and_then(|&(k, s)| (k == key).then_some(s))
    }

    /// Drops SLAM slot `s` from [`Self::slam_of`]'s index, if it is active.
    fn unindex_slam(&mut self, s: usize) {
        if self.slam[s].active
            && let Ok(i) = self.slam_index.binary_search(&(self.slam[s].key, s))
        {
            self.slam_index.remove(i);
        }
    }

    /// The EKF update with the batch's stacked projected rows `r₀ = H₀ δx + n₀`
    /// (`n₀ ~ 𝒩(0, σ² I)`), on the non-zero blocks of `H₀` only (`ws.blocks`: each row
    /// touches one run of clones, or a SLAM point's and the pose's columns):
    /// `Y = P H₀ᵀ = Σ_blocks P_{:,a..b} H₀[rows, a..b]ᵀ`, `S = H₀ Y + σ² I = L Lᵀ`,
    /// `Z = Y L⁻ᵀ`: `δx += Z L⁻¹ r₀`, `P ← P − Z Zᵀ` (= `P − K S Kᵀ`, one rank-`rows`
    /// update). Clears the batch.
    fn apply_rows(&mut self, ws: &mut Work) {
        let r = ws.rows;
        if r == 0 {
            return;
        }
        let mut c = 0;
        for inv in ws.involved.iter_mut() {
            c += usize::from(*inv);
            *inv = false;
        }
        let d = self.p.nrows();
        self.stats.batches += 1;
        self.stats.columns += c as u64;
        let at = |m: &DMatrix<f64>, i: usize, j: usize| Block {
            offset: i + j * m.nrows(),
            ld: m.nrows(),
        };
        // H₀ᵀ on the blocks.
        for blk in &ws.blocks {
            let (hbb, htb) = (at(&ws.hb, blk.r0, blk.a), at(&ws.ht, blk.a, blk.r0));
            transpose_into(
                blk.r1 - blk.r0,
                blk.b - blk.a,
                ws.hb.as_slice(),
                hbb,
                ws.ht.as_mut_slice(),
                htb,
            );
        }
        // Y = P H₀ᵀ, block by block: the block's rows of H₀ against the block's columns of P.
        let pd = self.p.nrows();
        // Zeroed except the factored features' columns, which `factored_y` overwrites whole
        // (`ws.factored` is in row order: each feature's `2m − 3` rows from its `r0`).
        let mut c0 = 0;
        for ff in &ws.factored {
            debug_assert!(ff.r0 >= c0);
            zero_block(&mut ws.y, (0, c0), (d, ff.r0 - c0));
            c0 = ff.r0 + 2 * ff.m - 3;
        }
        zero_block(&mut ws.y, (0, c0), (d, r - c0));
        for blk in ws.blocks.iter().filter(|b| !b.factored) {
            let yblk = at(&ws.y, 0, blk.r0);
            gemm_acc(GemmOperands {
                m: d,
                n: blk.r1 - blk.r0,
                k: blk.b - blk.a,
                alpha: 1.0,
                a: Lhs::Block(
                    self.p.as_slice(),
                    Block {
                        offset: blk.a * pd,
                        ld: pd,
                    },
                ),
                b: ws.ht.as_slice(),
                bb: at(&ws.ht, blk.a, blk.r0),
                c: ws.y.as_mut_slice(),
                cb: yblk,
                pack: &mut ws.pack,
            });
        }
        // The features' Y columns from their factors.
        factored_y(ws, self.p.as_slice(), pd, d);
        // S = H₀ Y on the upper triangle (each block's rows by 8-row panels, from the
        // panel's first row on), mirrored: exactly symmetric, then the pixel noise on the
        // diagonal.
        zero_block(&mut ws.s, (0, 0), (r, r));
        let sr = ws.s.nrows();
        for blk in &ws.blocks {
            for i0 in (blk.r0..blk.r1).step_by(8) {
                let sblk = at(&ws.s, i0, i0);
                gemm_acc(GemmOperands {
                    m: (blk.r1 - i0).min(8),
                    n: r - i0,
                    k: blk.b - blk.a,
                    alpha: 1.0,
                    a: Lhs::Block(ws.hb.as_slice(), at(&ws.hb, i0, blk.a)),
                    b: ws.y.as_slice(),
                    bb: at(&ws.y, blk.a, i0),
                    c: ws.s.as_mut_slice(),
                    cb: sblk,
                    pack: &mut ws.pack,
                });
            }
        }
        mirror_upper(ws.s.as_mut_slice(), sr, r);
        let sig2 = self.params.ekf.pixel_sigma * self.params.ekf.pixel_sigma;
        for a in 0..r {
            ws.s[(a, a)] += sig2;
        }
        // Clear the batch's blocks (every non-zero of H₀ is in one) for the next one.
        ws.factored.clear();
        ws.fj.clear();
        ws.fslots.clear();
        ws.fv.clear();
        for blk in ws.blocks.drain(..) {
            zero_block(
                &mut ws.hb,
                (blk.r0, blk.a),
                (blk.r1 - blk.r0, blk.b - blk.a),
            );
        }
        ws.rows = 0;
        if !cholesky_in_place(&mut ws.s, r, 1e-14, false) {
            self.stats.features_dropped += 1;
            return;
        }
        // Z = Y L⁻ᵀ in place of Y: the triangular solve Z Lᵀ = Y (no L⁻¹ formed).
        let (sb, lb) = (at(&ws.s, 0, 0), at(&ws.lit, 0, 0));
        transpose_into(r, r, ws.s.as_slice(), sb, ws.lit.as_mut_slice(), lb);
        let (yr, lr) = (ws.y.nrows(), ws.lit.nrows());
        solve_lower_t_right(SolveOperands {
            m: d,
            n: r,
            z: ws.y.as_mut_slice(),
            zld: yr,
            lt: ws.lit.as_slice(),
            ltld: lr,
            zp: &mut ws.zp,
            pack: &mut ws.pack,
        });
        ws.v.rows_mut(0, r).copy_from(&ws.rb.rows(0, r));
        forward_solve(&ws.s, r, &mut ws.v.as_mut_slice()[..r]);
        self.dx
            .gemv(1.0, &ws.y.view((0, 0), (d, r)), &ws.v.rows(0, r), 1.0);
        // P −= Z Zᵀ on the upper triangle, by 8 × 8 tiles from the diagonal on (half of the
        // product and an 8 × 8 corner per panel), each tile mirrored as it is written: `P`
        // is left exactly symmetric, so `inject` need not symmetrise it. Z comes packed in
        // 8-row panels from the solve, the layout both sides of a tile read.
        downdate_sym(self.p.as_mut_slice(), pd, d, &ws.zp, r);
    }

    fn update_mature(&mut self, o: &MatchedObservation) {
        let focal = self.camera.focal();
        let r_t = self.x.q.to_rotation_matrix().into_inner().transpose();
        let (y, xc) = observed_point(&r_t, &self.x.p, o, &o.world);
        if xc.z < 0.05 {
            return;
        }
        let ((u, v), jp) = pinhole(&xc, xc.z, focal);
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
        self.asymmetric = true;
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
        for (s, f) in self.slam.iter_mut().enumerate() {
            if f.active {
                f.world += v3(self.slam_offset + 3 * s);
            }
        }
        self.dx.as_mut_slice().fill(0.0);
        // Symmetrise what the frame's updates wrote (the 15-block always: the propagation's
        // `Φ P Φᵀ`; all of `P` after a mature-landmark update — the batched feature update
        // leaves `P` exactly symmetric, mirrored).
        let d = if self.asymmetric { self.p.nrows() } else { 15 };
        self.asymmetric = false;
        for j in 0..d {
            for i in 0..j {
                let m = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = m;
                self.p[(j, i)] = m;
            }
        }
    }
}

/// The error-state transition of one IMU step at first estimates
/// ([`MsckfParams::imu_first_estimates`]): from the step's start `x0` (the state before the
/// last update, for the first step after one) to its propagated end `x1`, in this crate's
/// convention (world `δp`, `δv`; body `δθ` with `R = R̂ Exp(δθ)`; biases).
fn fej_transition(x0: &NavState, x1: &NavState, dt: f64, g_w: &Vector3<f64>) -> M15 {
    let r0 = x0.q.to_rotation_matrix().into_inner();
    let r1 = x1.q.to_rotation_matrix().into_inner();
    let dp = x1.p - x0.p - x0.v * dt - g_w * (0.5 * dt * dt);
    let dv = x1.v - x0.v - g_w * dt;
    let i3 = Matrix3::identity() * dt;
    let mut a = M15::identity();
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&i3);
    a.fixed_view_mut::<3, 3>(0, 6)
        .copy_from(&(-(dp.cross_matrix() * r0)));
    a.fixed_view_mut::<3, 3>(3, 6)
        .copy_from(&(-(dv.cross_matrix() * r0)));
    a.fixed_view_mut::<3, 3>(3, 12).copy_from(&(-r0 * dt));
    a.fixed_view_mut::<3, 3>(6, 6)
        .copy_from(&(r1.transpose() * r0));
    a.fixed_view_mut::<3, 3>(6, 9).copy_from(&(-i3));
    a
}

/// The Y columns (`Y = P H₀ᵀ`) of the batch's factored features (`Work::factored`), from
/// `P` (`p`, leading dimension `pd`, `d` rows): `(H_x P)ᵀ = P H_xᵀ` (column `2k + a` is
/// `P_{:,clone k} J_k[a, :]ᵀ`), the three reflections from the right, then its columns 3..
/// are the feature's rows of `Y`. With AVX-512F or AVX2 (checked at run time) the same code
/// compiled for eight or four lanes (separate multiplies and adds, not contracted into fused
/// ones: bit-identical).
fn factored_y(ws: &mut Work, p: &[f64], pd: usize, d: usize) {
    dispatch!(
        (ws, p, pd, d);
        #[cfg(evstream_avx512)] ["avx512f"] => factored_y_avx512,
        ["avx2"] => factored_y_avx2;
        else factored_y_plain
    )
}

feature_builds!(
    factored_y_plain(ws: &mut Work, p: &[f64], pd: usize, d: usize);
    #[cfg(evstream_avx512)] factored_y_avx512 = "avx512f",
    factored_y_avx2 = "avx2",
);

/// [`factored_y`] for any CPU. Each `G` element's sum and each `w = G v` element's sum is
/// formed in a register over its terms in order (the rows in one pass, by chunks of 32 and 8
/// for `w`): the same operations, in the same order, as term by term over whole columns.
#[inline(always)]
fn factored_y_plain(ws: &mut Work, p: &[f64], pd: usize, d: usize) {
    const L: usize = 8;
    let (gr, yr) = (ws.gx.nrows(), ws.y.nrows());
    let gx = ws.gx.as_mut_slice();
    let ys = ws.y.as_mut_slice();
    for ff in &ws.factored {
        let n = 2 * ff.m;
        // Columns 2k and 2k + 1 of G: `Σ_b J_k[a, b] P[i, o + b]`, in the order of b.
        for k in 0..ff.m {
            let o = 15 + 6 * ws.fslots[ff.j0 + k];
            let jk = &ws.fj[ff.j0 + k];
            let (j0, j1): ([f64; 6], [f64; 6]) = (
                core::array::from_fn(|b| jk[(0, b)]),
                core::array::from_fn(|b| jk[(1, b)]),
            );
            let pc: [&[f64]; 6] = core::array::from_fn(|b| &p[(o + b) * pd..(o + b) * pd + d]);
            let (g0, g1) = gx[2 * k * gr..(2 * k + 2) * gr].split_at_mut(gr);
            for (i, (x0, x1)) in g0[..d].iter_mut().zip(&mut g1[..d]).enumerate() {
                let (mut s0, mut s1) = (j0[0] * pc[0][i], j1[0] * pc[0][i]);
                for b in 1..6 {
                    s0 += j0[b] * pc[b][i];
                    s1 += j1[b] * pc[b][i];
                }
                (*x0, *x1) = (s0, s1);
            }
        }
        for (q, &scale) in ff.scale.iter().enumerate() {
            if scale == 0.0 {
                continue;
            }
            let v = &ws.fv[ff.v0 + q * n..ff.v0 + (q + 1) * n];
            // w = G v, G ← G − scale · w vᵀ (columns q..: v is zero above row q).
            let (gq, wv) = gx.split_at_mut(n * gr);
            let w = &mut wv[..d];
            // Four chunks of 8 rows at a time (four independent sums in flight), then 8, then
            // single rows.
            let mut i0 = 0;
            while i0 + 4 * L <= d {
                gv_rows::<{ 4 * L }>(gq, gr, v, q, i0, w);
                i0 += 4 * L;
            }
            while i0 + L <= d {
                gv_rows::<L>(gq, gr, v, q, i0, w);
                i0 += L;
            }
            for i in i0..d {
                gv_rows::<1>(gq, gr, v, q, i, w);
            }
            for (t, &vt) in v.iter().enumerate().skip(q) {
                let f = scale * vt;
                for (x, y) in gq[t * gr..t * gr + d].iter_mut().zip(w.iter()) {
                    *x -= f * y;
                }
            }
        }
        for i in 0..n - 3 {
            let src = &gx[(3 + i) * gr..(3 + i) * gr + d];
            ys[(ff.r0 + i) * yr..(ff.r0 + i) * yr + d].copy_from_slice(src);
        }
    }
}

/// Rows `i0..i0 + C` of `w = G v` over the columns `t ≥ q` of `G` (`g`, leading dimension
/// `gr`): `v_q G[i, q] + v_{q+1} G[i, q + 1] + …`, summed in the order of `t` in registers.
#[inline(always)]
fn gv_rows<const C: usize>(g: &[f64], gr: usize, v: &[f64], q: usize, i0: usize, w: &mut [f64]) {
    let col =
        |t: usize| -> &[f64; C] { g[t * gr + i0..t * gr + i0 + C].try_into().expect("C rows") };
    let mut acc = [0.0f64; C];
    for (a, &y) in acc.iter_mut().zip(col(q)) {
        *a = v[q] * y;
    }
    for (t, &vt) in v.iter().enumerate().skip(q + 1) {
        for (a, &y) in acc.iter_mut().zip(col(t)) {
            *a += vt * y;
        }
    }
    w[i0..i0 + C].copy_from_slice(&acc);
}

/// A world point seen by observation `o` from the nominal pose `(R, p)` (`r_t = Rᵀ`): the
/// point in the update-time camera frame, `y = Rᵀ (world − p)`, and in the observing camera,
/// `x_c = ΔRᵀ (y − Δp)` (the observation's relative motion).
fn observed_point(
    r_t: &Matrix3<f64>,
    p: &Vector3<f64>,
    o: &MatchedObservation,
    world: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let y = r_t * (world - p);
    (y, o.rel_r.tr_mul(&(y - o.rel_p)))
}

/// The normalised projection of `x_c` at depth `z` and its Jacobian `∂(u, v)/∂x_c` in pixels
/// (`z` is `x_c.z`, or a floor of it where a Jacobian must stay finite).
fn pinhole(xc: &Vector3<f64>, z: f64, focal: f64) -> ((f64, f64), Matrix2x3<f64>) {
    let iz = 1.0 / z;
    let (u, v) = (xc.x * iz, xc.y * iz);
    (
        (u, v),
        Matrix2x3::new(iz, 0.0, -u * iz, 0.0, iz, -v * iz) * focal,
    )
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
        self.dx.as_mut_slice().fill(0.0);
        for c in &mut self.clones {
            c.active = false;
        }
        for f in &mut self.slam {
            f.active = false;
        }
        self.slam_index.clear();
        self.phi = M15::identity();
        self.phi_pending = false;
        self.prior = None;
        for mut f in self.features.drain(..).chain(self.pending.drain(..)) {
            f.obs.clear();
            self.spare.push(f.obs);
        }
        self.frames = 0;
        self.stats = MsckfStats::default();
    }

    fn propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let a = if self.params.imu_first_estimates {
            let start = self.prior.take().unwrap_or(self.x);
            let mut end = self.x;
            end.propagate(accel, gyro, dt, &self.g_w);
            fej_transition(&start, &end, dt, &self.g_w)
        } else {
            error_transition(&self.x, accel, gyro, dt)
        };
        let mut pii: M15 = self.p.fixed_view::<15, 15>(0, 0).into_owned();
        pii = a * pii * a.transpose();
        add_imu_noise(&mut pii, &self.params.ekf, dt);
        self.p.fixed_view_mut::<15, 15>(0, 0).copy_from(&pii);
        // The cross-covariance with the clones (zero without an active clone: localisation,
        // or the particle filter's shared part before its first clone): `P_IC ← Φ P_IC`,
        // applied once per update with the product of the steps' transitions.
        if self.clones.iter().any(|c| c.active) {
            self.phi = a * self.phi;
            self.phi_pending = true;
        }
        self.x.propagate(accel, gyro, dt, &self.g_w);
    }

    fn update(&mut self, observations: &[MatchedObservation], _dt: f64) {
        if observations.is_empty() {
            return;
        }
        self.frames += 1;
        if self.params.imu_first_estimates {
            self.prior = Some(self.x);
        }
        // Clones only serve features: none when no immature landmark is observed (localisation
        // against a known map, where this filter reduces to the ESKF).
        let clone_now = (self.frames - 1) % self.params.clone_every as u64 == 0
            && observations.iter().any(|o| !o.mature && o.slot.is_some());
        self.dx.as_mut_slice().fill(0.0);
        self.apply_phi();
        let serial = clone_now.then(|| self.augment());
        // Known landmarks (no slot: localisation against a known map) are fixed points indeed.
        let use_mature = self.params.use_mature;
        let in_slam = |f: &Self, o: &MatchedObservation| {
            o.slot
                .is_some_and(|s| f.slam_of((s.index, s.serial)).is_some())
        };
        for o in observations {
            if o.slot.is_none() || (use_mature && o.mature && !in_slam(self, o)) {
                self.update_mature(o);
            }
        }
        // SLAM features: one EKF-SLAM observation each, at the clone rate, into the batch.
        if self.params.slam_features > 0 && (self.frames - 1) % self.params.clone_every as u64 == 0
        {
            let mut ws = core::mem::take(&mut self.work);
            for o in observations {
                let Some(slot) = o.slot else { continue };
                if let Some(s) = self.slam_of((slot.index, slot.serial)) {
                    self.slam_rows(o, s, &mut ws);
                }
            }
            self.work = ws;
        }
        if let Some(serial) = serial {
            for o in observations.iter().filter(|o| !o.mature) {
                let Some(slot) = o.slot else { continue };
                let key = (slot.index, slot.serial);
                if self.slam_of(key).is_some() {
                    continue;
                }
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
                } else if self.features.len() < self.params.max_features
                    && let Some(mut v) = self.spare.pop()
                {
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
                    self.pending.push(f);
                }
            }
        }
        self.flush();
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

    /// The unobservable directions of visual-inertial navigation at state `x`: global
    /// translation (three columns) and yaw about gravity (`δp = ⌊e_z⌋ p`, `δv = ⌊e_z⌋ v`,
    /// `δθ = Rᵀ e_z` for `R = R̂ Exp(δθ)`), in the 15-dimensional error state.
    fn null_space(x: &NavState) -> SMatrix<f64, 15, 4> {
        let mut n = SMatrix::<f64, 15, 4>::zeros();
        n.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        let ez = Vector3::z();
        let r = x.q.to_rotation_matrix().into_inner();
        n.fixed_view_mut::<3, 1>(0, 3).copy_from(&ez.cross(&x.p));
        n.fixed_view_mut::<3, 1>(3, 3).copy_from(&ez.cross(&x.v));
        n.fixed_view_mut::<3, 1>(6, 3)
            .copy_from(&(r.transpose() * ez));
        n
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// The first-estimates transition maps the unobservable directions at the prior (the
        /// state before an update) onto those at the step's end, propagated from the
        /// corrected state, exactly; the per-step transition at the corrected state does not
        /// (the spurious information of the re-linearised EKF).
        #[test]
        fn the_first_estimates_transition_keeps_the_four_unobservable_directions(
            v in proptest::array::uniform12(-2.0f64..2.0),
            corr in proptest::array::uniform6(-0.05f64..0.05),
        ) {
            let g = gravity_world();
            let prior = NavState {
                p: Vector3::new(v[0], v[1], v[2]),
                v: Vector3::new(v[3], v[4], v[5]),
                q: UnitQuaternion::from_scaled_axis(Vector3::new(v[6], v[7], v[8])),
                ..NavState::default()
            };
            let mut post = prior;
            post.p += Vector3::new(corr[0], corr[1], corr[2]);
            post.q *= UnitQuaternion::from_scaled_axis(Vector3::new(corr[3], corr[4], corr[5]));
            let accel = Vector3::new(v[9], v[10], v[11]) - g;
            let gyro = Vector3::new(v[11], v[9], v[10]) * 0.5;
            let dt = 0.005;
            let mut end = post;
            end.propagate(&accel, &gyro, dt, &g);
            let kept = fej_transition(&prior, &end, dt, &g) * null_space(&prior) - null_space(&end);
            proptest::prop_assert!(kept.abs().max() < 1e-12, "{kept}");
            // Without first estimates, the corrected state's null space is not the prior's:
            // the transition then maps the prior's directions elsewhere.
            let lost = error_transition(&post, &accel, &gyro, dt) * null_space(&prior)
                - null_space(&end);
            proptest::prop_assume!(corr[0].hypot(corr[1]) > 0.01);
            proptest::prop_assert!(lost.abs().max() > 1e-4, "{lost}");
        }
    }

    /// The event-track preset changes the pixel noise only (to the ESKF's), and validates.
    #[test]
    fn the_event_track_preset_is_the_default_with_the_eskf_pixel_noise() {
        let events = MsckfParams::for_event_tracks();
        events.validate().unwrap();
        assert_eq!(events.ekf, EkfParams::default());
        assert!(MsckfParams::default().ekf.pixel_sigma < events.ekf.pixel_sigma);
        let back = MsckfParams {
            ekf: MsckfParams::default().ekf,
            ..events
        };
        assert_eq!(back, MsckfParams::default());
    }

    #[test]
    fn chi2_quantiles_match_the_tables() {
        for (k, q) in [(3, 11.345), (5, 15.086), (9, 21.666), (17, 33.409)] {
            let got = chi2_quantile(k, 0.99);
            assert!((got - q).abs() < 0.01 * q, "k {k}: {got} vs {q}");
        }
    }

    /// Replaces `obs` with the immature observations of the `points` in view (2 px from the
    /// border) of a camera at `(r, p)` (camera-to-world rotation, position): point `i` under
    /// slot `i`, its pixel moved by `noise()`, the map's prior for it at `depth` along its ray.
    fn observe(
        cam: &PinholeCamera,
        points: &[Vector3<f64>],
        r: &Matrix3<f64>,
        p: &Vector3<f64>,
        depth: f64,
        mut noise: impl FnMut() -> (f64, f64),
        obs: &mut Vec<MatchedObservation>,
    ) {
        obs.clear();
        for (i, x) in points.iter().enumerate() {
            let c = r.transpose() * (x - p);
            let Some((px, py)) = cam.project(&c) else {
                continue;
            };
            if !cam.contains(px, py, 2.0) {
                continue;
            }
            let (dx, dy) = noise();
            let (px, py) = (px + dx, py + dy);
            obs.push(MatchedObservation {
                uv: cam.normalize(px, py),
                px: (px, py),
                world: p + r * (c * (depth / c.z)),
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
                let r = q.to_rotation_matrix().into_inner();
                observe(&cam, &points, &r, &p, 3.0, || (0.0, 0.0), &mut obs);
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
            // The tests' simulated pixel noise is 1 px.
            ekf: EkfParams::default(),
            window: 10,
            clone_every: 3,
            slam_features: 0,
            ..MsckfParams::default()
        };
        let mut msckf = Msckf::new(params, cam).unwrap();
        let (rot, bias) = run(&mut msckf, 8.0, true);
        let mut slam = Msckf::new(
            MsckfParams {
                slam_features: 20,
                ..params
            },
            cam,
        )
        .unwrap();
        let (rot_s, bias_s) = run(&mut slam, 8.0, true);
        // The static scene keeps its points in view: as SLAM features they pin the attitude
        // (0.02° and 0.002 °/s against the odometry's 0.95° and 0.12 °/s when written).
        assert!(slam.stats().slam_updates > 0, "{:?}", slam.stats());
        assert!(
            rot_s < 0.5 * rot && bias_s < 0.5 * bias,
            "SLAM features {rot_s}° {bias_s}°/s vs odometry {rot}° {bias}°/s"
        );
        // Dead reckoning: 0.5 °/s for 4 s; the bias error stays 0.5 °/s.
        assert!(rot_ekf > 1.5 && bias_ekf > 0.45, "{rot_ekf}° {bias_ekf}°/s");
        assert!(msckf.stats().features > 100, "{:?}", msckf.stats());
        assert!(bias < 0.15, "bias error {bias}°/s, {:?}", msckf.stats());
        assert!(rot < 0.5 * rot_ekf, "{rot}° vs dead reckoning {rot_ekf}°");
    }

    /// The batched update on the touched columns (two clones, the pose and a SLAM feature),
    /// with the products of `dense`, is the textbook Kalman update
    /// `K = P Hᵀ (H P Hᵀ + σ² I)⁻¹`, `δx = K r`, `P − K H P`.
    /// Asserts that `f`'s correction and covariance are the textbook Kalman update of the
    /// prior `(dx0, p0)` with rows `h`, residuals `res` and the pixel noise of `params`, to
    /// `tol` relative.
    fn assert_textbook_update(
        f: &Msckf,
        p0: &DMatrix<f64>,
        dx0: &DVector<f64>,
        h: &DMatrix<f64>,
        res: &DVector<f64>,
        params: &MsckfParams,
        tol: f64,
    ) {
        let r = h.nrows();
        let sig2 = params.ekf.pixel_sigma * params.ekf.pixel_sigma;
        let s = h * p0 * h.transpose() + DMatrix::identity(r, r) * sig2;
        let k = p0 * h.transpose() * s.try_inverse().unwrap();
        let dx = dx0 + &k * res;
        let p1 = p0 - &k * h * p0;
        let e = (&f.dx - &dx).amax();
        assert!(e < tol * (1.0 + dx.amax()), "{e}");
        let err = (&f.p - &p1).amax();
        assert!(err < tol * p1.amax(), "{err} of {}", p1.amax());
    }

    /// Asserts that `apply_rows` left the batch empty: no rows, blocks or factored features,
    /// the row buffer zeroed and no column marked involved.
    fn assert_batch_cleared(ws: &Work) {
        assert_eq!(ws.rows, 0);
        assert!(ws.blocks.is_empty());
        assert!(ws.factored.is_empty() && ws.fj.is_empty() && ws.fv.is_empty());
        assert!(ws.hb.iter().all(|&x| x == 0.0) && !ws.involved.iter().any(|&i| i));
    }

    #[test]
    fn the_batched_update_is_the_kalman_update() {
        let params = MsckfParams {
            window: 4,
            min_observations: 2,
            slam_features: 2,
            slam_min_observations: 3,
            ..MsckfParams::default()
        };
        let mut f = Msckf::new(params, PinholeCamera::DVS240).unwrap();
        let (d, r) = (15 + 24 + 6, 9);
        let mut rng = crate::rng::SeededRng::new(11);
        let a = DMatrix::from_fn(d, d, |_, _| rng.unit() - 0.5);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d) * 0.1;
        f.p.copy_from(&p0);
        let mut ws = core::mem::take(&mut f.work);
        // Rows touching clones 1 and 3, the pose (δp, δθ) and SLAM feature 1 only.
        let touched = |j: usize| {
            (21..27).contains(&j)
                || (33..39).contains(&j)
                || j < 3
                || (6..9).contains(&j)
                || (42..45).contains(&j)
        };
        let h = DMatrix::from_fn(r, d, |_, j| if touched(j) { rng.unit() - 0.5 } else { 0.0 });
        let res = DVector::from_fn(r, |_, _| rng.unit() - 0.5);
        for i in 0..r {
            for j in 0..d {
                ws.hb[(i, j)] = h[(i, j)];
                ws.involved[j] |= touched(j);
            }
            ws.rb[i] = res[i];
        }
        for (a, b) in [(0, 9), (21, 27), (33, 39), (42, 45)] {
            ws.push_block(0, r, a, b);
        }
        ws.rows = r;
        f.apply_rows(&mut ws);
        assert_textbook_update(&f, &p0, &DVector::zeros(d), &h, &res, &params, 1e-10);
        assert_eq!(f.stats().batches, 1);
        assert_eq!(f.stats().columns, 12 + 6 + 3);
        assert_batch_cleared(&ws);
    }

    /// The update on a batch of many sparse blocks (a feature whose clones wrap around the
    /// window, features of different row counts and clone runs, two SLAM points whose pose
    /// columns merge into one block, blocks of more than one 8-row panel) is the textbook
    /// Kalman update of the dense `H₀`.
    #[test]
    fn the_block_sparse_batch_is_the_kalman_update() {
        let params = MsckfParams {
            window: 6,
            min_observations: 2,
            slam_features: 4,
            slam_min_observations: 3,
            ..MsckfParams::default()
        };
        let mut f = Msckf::new(params, PinholeCamera::DVS240).unwrap();
        let d = 15 + 36 + 12;
        assert_eq!(f.p.nrows(), d);
        let mut rng = crate::rng::SeededRng::new(17);
        let a = DMatrix::from_fn(d, d, |_, _| rng.unit() - 0.5);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d) * 0.1;
        f.p.copy_from(&p0);
        let mut ws = core::mem::take(&mut f.work);
        let (fo0, fo2) = (15 + 36, 15 + 36 + 6);
        // (rows, column ranges) in the order the filter appends them.
        type Group<'a> = (usize, usize, &'a [(usize, usize)]);
        let groups: [Group; 6] = [
            (0, 11, &[(39, 51), (15, 27)]), // clones 4, 5, 0, 1 (wrapped)
            (11, 14, &[(21, 33)]),          // clones 1, 2
            (14, 16, &[(fo0, fo0 + 3), (0, 9)]),
            (16, 18, &[(fo2, fo2 + 3), (0, 9)]),
            (18, 27, &[(21, 33)]), // clones 1, 2 again, not adjacent to rows 11..14
            (27, 30, &[(15, 51)]), // every clone
        ];
        let r = 30;
        let mut h = DMatrix::zeros(r, d);
        for &(r0, r1, ranges) in &groups {
            for &(a, b) in ranges {
                for i in r0..r1 {
                    for j in a..b {
                        // The SLAM rows' δv columns stay zero, as in `slam_rows`.
                        if !(a == 0 && (3..6).contains(&j)) {
                            h[(i, j)] = rng.unit() - 0.5;
                        }
                    }
                }
                ws.push_block(r0, r1, a, b);
            }
        }
        assert_eq!(ws.blocks.len(), 8);
        assert!(ws.blocks.contains(&RowBlock {
            r0: 14,
            r1: 18,
            a: 0,
            b: 9,
            factored: false,
        }));
        let res = DVector::from_fn(r, |_, _| rng.unit() - 0.5);
        for i in 0..r {
            for j in 0..d {
                ws.hb[(i, j)] = h[(i, j)];
                ws.involved[j] |= h[(i, j)] != 0.0;
            }
            ws.rb[i] = res[i];
        }
        ws.rows = r;
        f.apply_rows(&mut ws);
        assert_textbook_update(&f, &p0, &DVector::zeros(d), &h, &res, &params, 1e-10);
        assert_eq!(f.p, f.p.transpose());
        assert_batch_cleared(&ws);
    }

    /// Features through the filter's own path (`feature_rows`: triangulation, gate, the
    /// three reflections, a SLAM initialisation between them) and then the batched update,
    /// whose `Y = P H₀ᵀ` comes from the factors `Q⊥ᵀ (H_x P)`: the result is the textbook
    /// Kalman update with the dense rows `H₀` the batch holds and the `P` after the
    /// initialisation. One feature's clones wrap around the window (two blocks).
    /// The previous [`factored_y`]: term by term over whole columns (the bits the other builds
    /// must reproduce).
    fn factored_y_by_columns(ws: &mut Work, p: &[f64], pd: usize, d: usize) {
        let (gr, yr) = (ws.gx.nrows(), ws.y.nrows());
        let gx = ws.gx.as_mut_slice();
        let ys = ws.y.as_mut_slice();
        for ff in &ws.factored {
            let n = 2 * ff.m;
            for k in 0..ff.m {
                let o = 15 + 6 * ws.fslots[ff.j0 + k];
                let jk = &ws.fj[ff.j0 + k];
                for a in 0..2 {
                    let g = &mut gx[(2 * k + a) * gr..(2 * k + a) * gr + d];
                    for b in 0..6 {
                        let jab = jk[(a, b)];
                        let pc = &p[(o + b) * pd..(o + b) * pd + d];
                        if b == 0 {
                            for (x, y) in g.iter_mut().zip(pc) {
                                *x = jab * y;
                            }
                        } else {
                            for (x, y) in g.iter_mut().zip(pc) {
                                *x += jab * y;
                            }
                        }
                    }
                }
            }
            for (q, &scale) in ff.scale.iter().enumerate() {
                if scale == 0.0 {
                    continue;
                }
                let v = &ws.fv[ff.v0 + q * n..ff.v0 + (q + 1) * n];
                // w = G v, G ← G − scale · w vᵀ (columns q..: v is zero above row q).
                let (gq, wv) = gx.split_at_mut(n * gr);
                let w = &mut wv[..d];
                for (t, &vt) in v.iter().enumerate().skip(q) {
                    let col = &gq[t * gr..t * gr + d];
                    if t == q {
                        for (x, y) in w.iter_mut().zip(col) {
                            *x = vt * y;
                        }
                    } else {
                        for (x, y) in w.iter_mut().zip(col) {
                            *x += vt * y;
                        }
                    }
                }
                for (t, &vt) in v.iter().enumerate().skip(q) {
                    let f = scale * vt;
                    for (x, y) in gq[t * gr..t * gr + d].iter_mut().zip(w.iter()) {
                        *x -= f * y;
                    }
                }
            }
            for i in 0..n - 3 {
                let src = &gx[(3 + i) * gr..(3 + i) * gr + d];
                ys[(ff.r0 + i) * yr..(ff.r0 + i) * yr + d].copy_from_slice(src);
            }
        }
    }

    #[test]
    fn the_factored_feature_rows_give_the_kalman_update() {
        let params = MsckfParams {
            window: 6,
            min_observations: 3,
            slam_features: 1,
            slam_min_observations: 6,
            ..MsckfParams::default()
        };
        let cam = PinholeCamera::DVS240;
        let focal = cam.focal();
        let mut f = Msckf::new(params, cam).unwrap();
        let d = f.p.nrows();
        let mut rng = crate::rng::SeededRng::new(23);
        let a = DMatrix::from_fn(d, d, |_, _| rng.normal() * 0.002);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d) * 1e-5;
        f.p.copy_from(&p0);
        f.frames = 1;
        for serial in 4..10u64 {
            let k = serial as f64;
            f.clones[(serial % 6) as usize] = CloneSlot {
                r: UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.02 * k, 0.01 * k))
                    .to_rotation_matrix()
                    .into_inner(),
                p: Vector3::new(0.25 * k, 0.05 * k, 0.0),
                serial,
                active: true,
            };
        }
        f.next_clone = 10;
        let mut feature = |world: Vector3<f64>, serials: core::ops::Range<u64>, key| {
            let obs = serials
                .map(|serial| {
                    let c = f.clones[(serial % 6) as usize];
                    let xc = c.r.transpose() * (world - c.p);
                    FeatureObs {
                        clone: serial,
                        uv: (
                            xc.x / xc.z + 0.3 * rng.normal() / focal,
                            xc.y / xc.z + 0.3 * rng.normal() / focal,
                        ),
                        rel_r: Matrix3::identity(),
                        rel_p: Vector3::zeros(),
                    }
                })
                .collect();
            Feature {
                key,
                obs,
                seen: 9,
                world: world + Vector3::new(0.1, -0.1, 0.2),
            }
        };
        // Slots 4, 5, 0, 1, 2, 3 (wrapped, and a SLAM initialisation), then slots 0, 1, 2.
        let fa = feature(Vector3::new(2.0, 0.5, 4.0), 4..10, (1, 0));
        let fb = feature(Vector3::new(2.5, -0.4, 5.0), 6..9, (2, 0));
        let mut ws = core::mem::take(&mut f.work);
        assert!(f.feature_rows(&fa, &mut ws, None));
        assert!(f.feature_rows(&fb, &mut ws, None));
        assert!(f.slam[0].active, "{:?}", f.stats());
        assert_eq!(ws.factored.len(), 2);
        assert_eq!(ws.blocks.len(), 3);
        let r = ws.rows;
        assert_eq!(r, 9 + 3);
        // Both builds of the factored product agree bit for bit, and with the previous,
        // column-by-column one.
        let mut w2 = ws.clone();
        let mut w0 = ws.clone();
        factored_y(&mut ws, f.p.as_slice(), d, d);
        factored_y_plain(&mut w2, f.p.as_slice(), d, d);
        factored_y_by_columns(&mut w0, f.p.as_slice(), d, d);
        assert_eq!(ws.y.view((0, 0), (d, r)), w2.y.view((0, 0), (d, r)));
        let bits = |w: &Work| -> alloc::vec::Vec<u64> {
            w.y.view((0, 0), (d, r))
                .iter()
                .map(|x| x.to_bits())
                .collect()
        };
        assert_eq!(bits(&ws), bits(&w0));
        // The dispatched build is the AVX-512 one where the CPU has it: AVX2 as well.
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if std::is_x86_feature_detected!("avx2") {
            let mut w3 = w2.clone();
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { factored_y_avx2(&mut w3, f.p.as_slice(), d, d) };
            assert_eq!(w3.y.view((0, 0), (d, r)), w2.y.view((0, 0), (d, r)));
        }
        assert!(ws.y.view((0, 0), (d, r)).amax() > 0.0);
        let h = ws.hb.view((0, 0), (r, d)).into_owned();
        let res = ws.rb.rows(0, r).into_owned();
        let (p1, dx1) = (f.p.clone(), f.dx.clone());
        // Stale scratch: every column of Y the update reads must be written (zeroed or
        // overwritten by the factors) first.
        ws.y.as_mut_slice().fill(f64::NAN);
        f.apply_rows(&mut ws);
        assert_textbook_update(&f, &p1, &dx1, &h, &res, &params, 1e-9);
        assert_batch_cleared(&ws);
    }

    /// One tracker jump in a track: with `feature_outlier_px` the jump (and only it) is removed
    /// and the rest of the track is used; without it the χ² test rejects the whole track.
    #[test]
    fn an_outlier_observation_is_removed_and_the_rest_of_the_track_used() {
        let run = |outlier_px: f64| {
            let params = MsckfParams {
                window: 8,
                slam_features: 0,
                feature_outlier_px: outlier_px,
                ..MsckfParams::default()
            };
            let cam = PinholeCamera::DVS240;
            let focal = cam.focal();
            let mut f = Msckf::new(params, cam).unwrap();
            let d = f.p.nrows();
            f.p.copy_from(&(DMatrix::identity(d, d) * 1e-6));
            f.frames = 1;
            for serial in 0..8u64 {
                let k = serial as f64;
                f.clones[serial as usize] = CloneSlot {
                    r: UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.02 * k, 0.0))
                        .to_rotation_matrix()
                        .into_inner(),
                    p: Vector3::new(0.1 * k, 0.0, 0.0),
                    serial,
                    active: true,
                };
            }
            f.next_clone = 8;
            let world = Vector3::new(0.5, 0.2, 4.0);
            let mut rng = crate::rng::SeededRng::new(5);
            let obs: Vec<FeatureObs> = (0..8u64)
                .map(|serial| {
                    let c = f.clones[serial as usize];
                    let xc = c.r.transpose() * (world - c.p);
                    // Observation 5 jumps by 9 px.
                    let jump = if serial == 5 { 9.0 } else { 0.0 };
                    FeatureObs {
                        clone: serial,
                        uv: (
                            xc.x / xc.z + (0.3 * rng.normal() + jump) / focal,
                            xc.y / xc.z + 0.3 * rng.normal() / focal,
                        ),
                        rel_r: Matrix3::identity(),
                        rel_p: Vector3::zeros(),
                    }
                })
                .collect();
            let mut feature = Feature {
                key: (1, 0),
                obs,
                seen: 7,
                world: world + Vector3::new(0.05, 0.0, 0.3),
            };
            let mut ws = core::mem::take(&mut f.work);
            let triangulated = f.remove_outliers(&mut feature, &mut ws);
            let used = f.feature_rows(&feature, &mut ws, triangulated);
            let clones: Vec<u64> = feature.obs.iter().map(|o| o.clone).collect();
            (used, clones, f.stats())
        };
        let (used, clones, stats) = run(4.0);
        assert!(used, "{stats:?}");
        assert_eq!(clones, [0, 1, 2, 3, 4, 6, 7]);
        assert_eq!((stats.outliers_removed, stats.features_gated), (1, 0));
        let (used, clones, stats) = run(f64::INFINITY);
        assert!(!used);
        assert_eq!(clones.len(), 8);
        assert_eq!((stats.outliers_removed, stats.features_gated), (0, 1));
    }

    /// Marginalising a SLAM feature drops its rows and columns and leaves every other entry
    /// of `P` as it was (the marginal of a Gaussian); a later update is then the update of
    /// the reduced state.
    #[test]
    fn marginalising_a_slam_feature_leaves_the_rest_of_the_covariance() {
        let params = MsckfParams {
            window: 3,
            slam_features: 3,
            slam_min_observations: 3,
            ..MsckfParams::default()
        };
        let mut f = Msckf::new(params, PinholeCamera::DVS240).unwrap();
        let d = 15 + 18 + 9;
        let mut rng = crate::rng::SeededRng::new(5);
        let a = DMatrix::from_fn(d, d, |_, _| rng.unit() - 0.5);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d) * 0.1;
        f.p.copy_from(&p0);
        for s in &mut f.slam {
            s.active = true;
        }
        f.frames = 5;
        f.slam[1].seen = 2;
        f.slam[0].seen = 4;
        f.slam[2].seen = 4;
        // Full: the least recently seen feature (1, columns 36..39) makes room.
        assert_eq!(f.slam_slot(), Some(1));
        assert!(!f.slam[1].active && f.slam[0].active && f.slam[2].active);
        assert_eq!(f.stats().slam_marginalised, 1);
        let gone = |i: usize| (36..39).contains(&i);
        for i in 0..d {
            for j in 0..d {
                if gone(i) || gone(j) {
                    assert_eq!(f.p[(i, j)], 0.0, "({i}, {j})");
                } else {
                    assert_eq!(f.p[(i, j)], p0[(i, j)], "({i}, {j})");
                }
            }
        }
        // Every feature seen in this frame: no room.
        f.slam[1].active = true;
        f.slam[1].seen = 5;
        f.slam[0].seen = 5;
        f.slam[2].seen = 5;
        assert_eq!(f.slam_slot(), None);
        f.slam[1].active = false;
        // An update on the remaining columns equals the update of the reduced state.
        let keep: Vec<usize> = (0..d).filter(|&i| !gone(i)).collect();
        let pr = DMatrix::from_fn(keep.len(), keep.len(), |i, j| p0[(keep[i], keep[j])]);
        let (r, dk) = (4, keep.len());
        let hr = DMatrix::from_fn(r, dk, |_, _| rng.unit() - 0.5);
        let res = DVector::from_fn(r, |_, _| rng.unit() - 0.5);
        let mut ws = core::mem::take(&mut f.work);
        for i in 0..r {
            for (jr, &j) in keep.iter().enumerate() {
                ws.hb[(i, j)] = hr[(i, jr)];
                ws.involved[j] = true;
            }
            ws.rb[i] = res[i];
        }
        ws.push_block(0, r, 0, 36);
        ws.push_block(0, r, 39, d);
        ws.rows = r;
        f.apply_rows(&mut ws);
        let sig2 = params.ekf.pixel_sigma * params.ekf.pixel_sigma;
        let sm = &hr * &pr * hr.transpose() + DMatrix::identity(r, r) * sig2;
        let k = &pr * hr.transpose() * sm.try_inverse().unwrap();
        let p1 = &pr - &k * &hr * &pr;
        for (ir, &i) in keep.iter().enumerate() {
            for (jr, &j) in keep.iter().enumerate() {
                assert!((f.p[(i, j)] - p1[(ir, jr)]).abs() < 1e-10, "({i}, {j})");
            }
        }
        for i in 0..d {
            for j in 36..39 {
                assert_eq!(f.p[(i, j)], 0.0);
                assert_eq!(f.p[(j, i)], 0.0);
            }
        }
    }

    /// Delayed initialisation of a SLAM feature through the filter's own path (triangulation,
    /// gate, Householder split, initialisation, the null-space rows' update): over repeated
    /// draws of the clones' true errors from their covariance and of the pixel noise, the
    /// point's error against its initial covariance has mean NEES 3 (consistent), and the
    /// point is correlated with the clones that saw it.
    #[test]
    fn slam_initialisation_is_consistent() {
        let params = MsckfParams {
            window: 6,
            min_observations: 3,
            slam_features: 1,
            slam_min_observations: 6,
            ..MsckfParams::default()
        };
        let cam = PinholeCamera::DVS240;
        let focal = cam.focal();
        let mut f = Msckf::new(params, cam).unwrap();
        let mut rng = crate::rng::SeededRng::new(3);
        let truth = Vector3::new(0.4, -0.3, 4.0);
        let (mut nees, mut n) = (0.0, 0);
        let trials = 300;
        for _ in 0..trials {
            f.reset(&NavState::default());
            f.frames = 1;
            // Clone covariance: correlated, ≈ 1 cm and 0.25° per clone.
            let c = 36;
            let a = DMatrix::from_fn(c, c, |_, _| rng.normal() * 0.001);
            let mut pcc = &a * a.transpose();
            for i in 0..c {
                pcc[(i, i)] += if i % 6 < 3 { 1e-4 } else { 1e-5 };
            }
            f.p.view_mut((15, 15), (c, c)).copy_from(&pcc);
            let l = pcc.clone().cholesky().unwrap().l();
            let e = &l * DVector::from_fn(c, |_, _| rng.normal());
            let mut obs = Vec::new();
            for k in 0..6 {
                let rhat =
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.02 * k as f64, 0.0))
                        .to_rotation_matrix()
                        .into_inner();
                let phat = Vector3::new(0.25 * k as f64, 0.05 * k as f64, 0.0);
                f.clones[k] = CloneSlot {
                    r: rhat,
                    p: phat,
                    serial: k as u64,
                    active: true,
                };
                let ep = Vector3::new(e[6 * k], e[6 * k + 1], e[6 * k + 2]);
                let et = Vector3::new(e[6 * k + 3], e[6 * k + 4], e[6 * k + 5]);
                let rt = rhat
                    * UnitQuaternion::from_scaled_axis(et)
                        .to_rotation_matrix()
                        .into_inner();
                let xc = rt.transpose() * (truth - (phat + ep));
                let sig = params.ekf.pixel_sigma / focal;
                obs.push(FeatureObs {
                    clone: k as u64,
                    uv: (
                        xc.x / xc.z + sig * rng.normal(),
                        xc.y / xc.z + sig * rng.normal(),
                    ),
                    rel_r: Matrix3::identity(),
                    rel_p: Vector3::zeros(),
                });
            }
            f.next_clone = 6;
            f.pending.push(Feature {
                key: (7, 0),
                obs,
                seen: 5,
                world: truth + Vector3::new(0.3, -0.2, 0.5),
            });
            f.flush();
            if !f.slam[0].active {
                continue;
            }
            let fo = f.slam_offset;
            let est = f.slam[0].world + f.dx.rows(fo, 3);
            let pff: Matrix3<f64> = f.p.fixed_view::<3, 3>(fo, fo).into_owned();
            let err = truth - est;
            nees += (err.transpose() * pff.try_inverse().unwrap() * err)[0];
            n += 1;
            // Correlated with the clones, not with the (uncorrelated) 15-state.
            assert!(f.p.view((fo, 15), (3, c)).amax() > 1e-6);
            assert!(f.p.view((fo, 0), (3, 15)).amax() < 1e-15);
        }
        assert!(
            n > trials * 9 / 10,
            "{n} of {trials} initialised, {:?}",
            f.stats()
        );
        let mean = nees / n as f64;
        // Mean of n χ²₃ draws: 3 ± 3.3 · sqrt(6 / n) at 99.9 %.
        assert!(
            (mean - 3.0).abs() < 3.3 * (6.0 / n as f64).sqrt(),
            "mean NEES {mean} over {n}"
        );
    }

    /// The filter parameters of the `run_loops` tests: the ESKF's 1 px pixel noise (the
    /// tests' simulated noise), a 10-clone window and `slam_features` SLAM slots.
    fn loop_params(slam_features: usize) -> MsckfParams {
        MsckfParams {
            ekf: EkfParams::default(),
            window: 10,
            slam_features,
            ..MsckfParams::default()
        }
    }

    /// `slam_of`'s index is in step with the slots: one entry per active slot, each key found
    /// at the slot a scan of the slots finds, inactive keys not found.
    fn assert_slam_index(f: &Msckf) {
        let active = f.slam.iter().filter(|x| x.active).count();
        assert_eq!(f.slam_index.len(), active);
        for x in &f.slam {
            let scan = f.slam.iter().position(|y| y.active && y.key == x.key);
            assert_eq!(f.slam_of(x.key), scan, "{:?}", x.key);
        }
    }

    /// Loops of radius 1.5 m, the camera looking outwards at 40 points on a wall 5 m away,
    /// with noisy IMU readings (0.01 g, 0.1 °/s per sample), an unknown gyro bias and 1 px
    /// pixel noise. Each point leaves the view and comes back a loop later under the same
    /// landmark slot (the shared map's re-identification). Returns the position error (m) at
    /// the end of each loop.
    fn run_loops(f: &mut Msckf, loops: usize, seed: u64) -> Vec<f64> {
        let period = 6.0;
        let (radius, w) = (1.5, core::f64::consts::TAU / period);
        let bias = Vector3::new(
            0.3f64.to_radians(),
            -0.2f64.to_radians(),
            0.1f64.to_radians(),
        );
        let g = gravity_world();
        let mut rng = crate::rng::SeededRng::new(seed);
        let points: Vec<Vector3<f64>> = (0..40)
            .map(|_| {
                let a = rng.unit() * core::f64::consts::TAU;
                let r = 5.0 + rng.unit();
                Vector3::new(r * a.cos(), r * a.sin(), rng.unit() * 2.0 - 1.0)
            })
            .collect();
        // Camera axes in the world: x = −y_w, y = −z_w, z = x_w, turned by the heading.
        let r0 = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let truth = |t: f64| {
            let a = w * t;
            let rz = Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
            let p = Vector3::new(a.cos(), a.sin(), 0.0) * radius;
            let v = Vector3::new(-a.sin(), a.cos(), 0.0) * (radius * w);
            let acc = -Vector3::new(a.cos(), a.sin(), 0.0) * (radius * w * w);
            (rz * r0, p, v, acc)
        };
        let (r_start, _, v0, _) = truth(0.0);
        let start = NavState {
            p: Vector3::new(radius, 0.0, 0.0),
            v: v0,
            q: UnitQuaternion::from_matrix(&r_start),
            ..NavState::default()
        };
        f.reset(&start);
        let omega_b = r0.transpose() * Vector3::new(0.0, 0.0, w);
        let cam = PinholeCamera::DVS240;
        let dt = 0.005;
        let steps_per_loop = (period / dt) as usize;
        let mut obs = Vec::new();
        let mut errors = Vec::new();
        let (sa, sg) = (0.01 * crate::estimate::imu::GRAVITY, 0.1f64.to_radians());
        for k in 0..loops * steps_per_loop {
            let t = k as f64 * dt;
            let (r, _, _, acc) = truth(t + 0.5 * dt);
            let noise = |rng: &mut crate::rng::SeededRng, s: f64| {
                Vector3::new(rng.normal(), rng.normal(), rng.normal()) * s
            };
            let accel = r.transpose() * (acc - g) + noise(&mut rng, sa);
            let gyro = omega_b + bias + noise(&mut rng, sg);
            f.propagate(&accel, &gyro, dt);
            if k % 2 == 1 {
                let (r, p, _, _) = truth(t + dt);
                let noise = || (rng.normal(), rng.normal());
                observe(&cam, &points, &r, &p, 4.0, noise, &mut obs);
                f.update(&obs, 0.01);
                assert_slam_index(f);
            }
            if (k + 1) % steps_per_loop == 0 {
                let (_, p, _, _) = truth(t + dt);
                errors.push((f.estimate().0.p - p).norm());
            }
        }
        errors
    }

    /// SLAM features in the state pull the drift back when their points come back into view
    /// a loop later: the odometry (no SLAM features) drifts loop after loop, the hybrid filter
    /// ends closer to the truth, and its features are observed again after being out of view.
    #[test]
    fn a_revisit_pulls_the_drift_back() {
        let cam = PinholeCamera::DVS240;
        let base = loop_params(0);
        let slam_params = loop_params(40);
        let (mut odo_sum, mut slam_sum) = (0.0, 0.0);
        for seed in [1, 2] {
            let mut odo = Msckf::new(base, cam).unwrap();
            let e_odo = run_loops(&mut odo, 3, seed);
            let mut slam = Msckf::new(slam_params, cam).unwrap();
            let e_slam = run_loops(&mut slam, 3, seed);
            // The points seen in the first loop pull the drift of the first loop back.
            assert!(e_slam[2] < 0.5 * e_slam[0], "seed {seed}: {e_slam:?}");
            assert!(
                slam.stats().slam_revisits > 0,
                "seed {seed}: {:?}",
                slam.stats()
            );
            assert_eq!(odo.stats().slam_revisits, 0);
            odo_sum += e_odo[2];
            slam_sum += e_slam[2];
        }
        assert!(slam_sum < 0.5 * odo_sum, "{slam_sum} vs {odo_sum}");
    }

    /// With fewer SLAM slots than points in view, least-recently-seen marginalisation drops
    /// every point before it comes back a loop later: no revisit. Kept points
    /// (`slam_keepers`) stay through the absence and are observed again.
    #[test]
    fn kept_points_are_observed_again_after_an_absence() {
        let cam = PinholeCamera::DVS240;
        let lru = loop_params(8);
        let keep = MsckfParams {
            slam_keepers: 4,
            ..lru
        };
        for seed in [1, 2] {
            let mut a = Msckf::new(lru, cam).unwrap();
            run_loops(&mut a, 2, seed);
            let mut b = Msckf::new(keep, cam).unwrap();
            run_loops(&mut b, 2, seed);
            let (sa, sb) = (a.stats(), b.stats());
            assert!(sb.slam_revisits > 0, "seed {seed}: {sb:?}");
            assert!(
                sb.slam_revisits > 2 * sa.slam_revisits,
                "seed {seed}: {sa:?} {sb:?}"
            );
            assert!(b.slam.iter().filter(|f| f.keeper).count() <= 4);
        }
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
                feature_outlier_px: 0.0,
                ..MsckfParams::default()
            },
            MsckfParams {
                feature_outlier_px: f64::NAN,
                ..MsckfParams::default()
            },
            MsckfParams {
                min_depth: 5.0,
                max_depth: 1.0,
                ..MsckfParams::default()
            },
            MsckfParams {
                window: 8,
                slam_min_observations: 9,
                ..MsckfParams::default()
            },
            MsckfParams {
                slam_max_relative_sigma: 0.0,
                ..MsckfParams::default()
            },
            MsckfParams {
                slam_features: 129,
                ..MsckfParams::default()
            },
            MsckfParams {
                slam_keepers: 30,
                ..MsckfParams::default()
            },
        ] {
            assert!(Msckf::new(p, PinholeCamera::DVS240).is_err(), "{p:?}");
        }
    }
}
