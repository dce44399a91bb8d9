//! The visual-inertial front end shared by the particle filter and the EKF baseline:
//! [`VioStage`] consumes the time-merged stream of IMU samples and feature-track updates
//! ([`VioInput`]), integrates the IMU, gathers track updates into short observation frames,
//! binds them to landmarks of the shared [`LandmarkMap`], hands the matched observations to a
//! [`VioFilter`] and emits a [`PoseEstimate`] after every update. `no_std`; no allocation per
//! item once the buffers have grown to their bounds.
//!
//! # Timing
//!
//! - An IMU sample at `t` propagates the filter from its current time to `t` with the mean of
//!   the previous and the new reading (trapezoidal), explicit `dt`.
//! - Track updates are undistorted to normalised coordinates and gathered into a frame (the
//!   latest update per track). A frame closes at the first input at or after
//!   `frame_open + frame_period`: the filter is propagated to the frame time
//!   `t_f = max(filter time, last update)` with the held IMU reading and updated once with all
//!   of the frame's observations. Updates in a frame have different times (the tracker is
//!   asynchronous): each one carries the relative motion `(ΔR_j, Δp_j)` between its own time and
//!   `t_f`, taken from a reference integration of the mean state, so that an estimator predicts
//!   it from the pose at its own time (`R_j = R ΔR_j`, `p_j = p + R Δp_j`) and not from `t_f`.
//! - Without features (or with `use_features = false`, the IMU-only estimator), a pose is
//!   emitted every `pose_period` of IMU time after a prediction-only update.
//!
//! Every decision depends only on the content of the stream, so the output does not depend on
//! how it is cut into packets (property-tested with `StageHarness`).

use alloc::vec::Vec;

use nalgebra::{Matrix3, Matrix6, Vector3};

use super::camera::PinholeCamera;
use super::imu::{NavState, gravity_world};
use super::map::{LandmarkMap, MapParams};
use super::track::{TrackUpdate, VioInput};
use crate::event::{Pose, TimeDelta, Timed, Timestamp};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// One observation of a mature landmark, as an estimator uses it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchedObservation {
    /// Observed normalised image coordinates (undistorted `X/Z, Y/Z`).
    pub uv: (f64, f64),
    /// Observed pixel position (for density-adaptive bandwidths).
    pub px: (f64, f64),
    /// The landmark, world frame, m.
    pub world: Vector3<f64>,
    /// Covariance of `world`, m².
    pub world_cov: Matrix3<f64>,
    /// Rotation from the camera at the observation's time to the camera at the update time:
    /// the pose at the observation is `R ΔR`, `p + R Δp` for an update-time pose `(R, p)`.
    pub rel_r: Matrix3<f64>,
    /// See `rel_r`: `Δp`, in the update-time camera frame, m.
    pub rel_p: Vector3<f64>,
    /// The shared map's slot of the landmark (`None` for a landmark of a known map): what a
    /// filter with its own landmark estimates ([`VioFilter::own_landmarks`]) keys them by.
    pub slot: Option<LandmarkSlot>,
    /// The shared map's landmark is mature (its `world` is usable as a fixed point). Filters
    /// with [`VioFilter::own_landmarks`] or [`VioFilter::immature_observations`] are also
    /// handed immature ones.
    pub mature: bool,
}

/// A landmark's slot in the shared [`LandmarkMap`] and the serial of the landmark holding it
/// (a slot is reused when its landmark is deleted or evicted).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LandmarkSlot {
    /// Slot index.
    pub index: u32,
    /// Serial of the landmark in the slot.
    pub serial: u32,
}

impl MatchedObservation {
    /// The landmark in the observing camera's frame, for an update-time camera at `(r_t, p)`
    /// where `r_t` is the transposed (world → camera) rotation.
    #[inline(always)]
    pub fn camera_point(&self, r_t: &Matrix3<f64>, p: &Vector3<f64>) -> Vector3<f64> {
        self.rel_r.tr_mul(&(r_t * (self.world - p) - self.rel_p))
    }
}

/// A filter the front end can drive.
pub trait VioFilter {
    /// Restarts from `state` (the initial estimate).
    fn reset(&mut self, state: &NavState);
    /// Integrates one IMU reading over `dt` seconds.
    fn propagate(&mut self, accel: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64);
    /// One measurement step `dt` seconds after the previous one, with the observations of
    /// mature landmarks (possibly none: a prediction-only step).
    fn update(&mut self, observations: &[MatchedObservation], dt: f64);
    /// The current estimate and the covariance of `(δp, δθ)` (world position, body-frame
    /// rotation error), m² and rad².
    fn estimate(&self) -> (NavState, Matrix6<f64>);
    /// The filter's name in stats.
    fn name(&self) -> &'static str;
    /// `true` if the filter keeps its own estimates of the landmarks (per particle, FastSLAM):
    /// unless the map holds known landmarks (localisation), it is then handed every bound
    /// observation, mature in the shared map or not, each with its [`LandmarkSlot`]; the
    /// shared map only associates tracks with landmarks. Default `false`: only mature
    /// landmarks, used at the shared map's estimate.
    fn own_landmarks(&self) -> bool {
        false
    }
    /// `true` if the filter uses the bearings of landmarks that are not mature yet (the
    /// multi-state constraint filter, [`ekf::msckf`](crate::estimate::ekf::msckf)): unless
    /// the map holds known landmarks, it is then handed every bound observation with its
    /// [`LandmarkSlot`] and [`MatchedObservation::mature`], mature ones still at the shared
    /// map's estimate. Default `false`.
    fn immature_observations(&self) -> bool {
        false
    }
}

/// A pose estimate: the filter's mean state and the covariance of its pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEstimate {
    /// Time of the estimate.
    pub t: Timestamp,
    /// Mean state.
    pub state: NavState,
    /// Covariance of `(δp, δθ)`: world position (m²), body-frame rotation error (rad²).
    pub covariance: Matrix6<f64>,
    /// Matched observations used by the update that produced it (0 for IMU-only poses).
    pub observations: u16,
}

impl PoseEstimate {
    /// The pose part.
    pub fn pose(&self) -> Pose {
        self.state.pose(self.t)
    }
}

impl Timed for PoseEstimate {
    #[inline]
    fn time(&self) -> Timestamp {
        self.t
    }
}

/// Parameters of the front end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VioParams {
    /// Length of an observation frame. Default 10 ms (one update per track of a 100 Hz
    /// tracker).
    pub frame_period: TimeDelta,
    /// Pose output period when no frame closes. Default 10 ms.
    pub pose_period: TimeDelta,
    /// Use the feature tracks (`false`: the IMU-only estimator). Default `true`.
    pub use_features: bool,
    /// Observations per frame at most (the latest per track). Default 256.
    pub max_frame: usize,
    /// Ignore track updates closer than this to the image border, pixels. Default 2.
    pub border_px: f64,
    /// The landmark map.
    pub map: MapParams,
}

impl Default for VioParams {
    fn default() -> Self {
        VioParams {
            frame_period: TimeDelta::from_millis(10),
            pose_period: TimeDelta::from_millis(10),
            use_features: true,
            max_frame: 256,
            border_px: 2.0,
            map: MapParams::default(),
        }
    }
}

impl VioParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !self.frame_period.is_positive() {
            return Err(ParamError::new(
                "vio",
                "frame_period_us",
                self.frame_period.as_micros(),
                "> 0",
            ));
        }
        if !self.pose_period.is_positive() {
            return Err(ParamError::new(
                "vio",
                "pose_period_us",
                self.pose_period.as_micros(),
                "> 0",
            ));
        }
        if self.max_frame == 0 {
            return Err(ParamError::new("vio", "max_frame", 0, "> 0"));
        }
        if self.border_px.is_nan() || self.border_px < 0.0 {
            return Err(ParamError::new("vio", "border_px", self.border_px, "≥ 0"));
        }
        self.map.validate()
    }
}

#[derive(Clone, Copy, Debug)]
struct FrameEntry {
    id: u32,
    t: Timestamp,
    uv: (f64, f64),
    px: (f64, f64),
    /// Reference camera pose at `t`.
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

/// Counts of what the front end did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VioStats {
    /// IMU samples integrated.
    pub imu_samples: u64,
    /// Track updates used.
    pub track_updates: u64,
    /// Track updates ignored (before the start, at the border, IMU-only mode, frame full).
    pub track_updates_ignored: u64,
    /// Measurement updates with at least one matched observation.
    pub updates: u64,
    /// Matched observations handed to the filter in all.
    pub matched: u64,
}

/// The visual-inertial estimator stage; see the [module docs](self). `PfStage` and `EkfStage`
/// are this stage over the particle filter and the EKF.
#[derive(Clone, Debug)]
pub struct VioStage<F> {
    filter: F,
    camera: PinholeCamera,
    params: VioParams,
    map: LandmarkMap,
    g_w: Vector3<f64>,
    /// Mean-state integration used for the relative motion within a frame.
    reference: NavState,
    /// Time the filter and the reference are at.
    t: Timestamp,
    held: Option<(Vector3<f64>, Vector3<f64>)>,
    frame: Vec<FrameEntry>,
    matched: Vec<MatchedObservation>,
    bound: Vec<Option<usize>>,
    frame_open: Option<Timestamp>,
    last_update: Timestamp,
    last_emit: Timestamp,
    stats: StageStats,
    vio: VioStats,
}

impl<F: VioFilter> VioStage<F> {
    /// A stage starting at `initial` at time `t0` (inputs before `t0` are ignored, except that
    /// the last IMU reading before it is held); fails if `params` are out of range.
    pub fn new(
        mut filter: F,
        camera: PinholeCamera,
        params: VioParams,
        initial: NavState,
        t0: Timestamp,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        filter.reset(&initial);
        Ok(VioStage {
            filter,
            camera,
            map: LandmarkMap::new(params.map)?,
            g_w: gravity_world(),
            reference: initial,
            t: t0,
            held: None,
            frame: Vec::with_capacity(params.max_frame),
            matched: Vec::with_capacity(params.max_frame),
            bound: Vec::with_capacity(params.max_frame),
            frame_open: None,
            last_update: t0,
            last_emit: t0,
            params,
            stats: StageStats::default(),
            vio: VioStats::default(),
        })
    }

    /// The filter.
    pub fn filter(&self) -> &F {
        &self.filter
    }

    /// The landmark map.
    pub fn map(&self) -> &LandmarkMap {
        &self.map
    }

    /// The landmark map, to seed it with known landmarks (localisation mode).
    pub fn map_mut(&mut self) -> &mut LandmarkMap {
        &mut self.map
    }

    /// Front-end counts.
    pub fn vio_stats(&self) -> VioStats {
        self.vio
    }

    fn propagate_to(&mut self, t: Timestamp, reading: Option<(Vector3<f64>, Vector3<f64>)>) {
        let dt = (t - self.t).as_secs_f64();
        if dt > 0.0 {
            if let Some((a, g)) = reading.or(self.held) {
                self.filter.propagate(&a, &g, dt);
                self.reference.propagate(&a, &g, dt, &self.g_w);
            }
            self.t = t;
        }
    }

    fn emit(&mut self, observations: usize, out: &mut Vec<PoseEstimate>) {
        let (state, covariance) = self.filter.estimate();
        out.push(PoseEstimate {
            t: self.t,
            state,
            covariance,
            observations: observations.min(usize::from(u16::MAX)) as u16,
        });
        self.stats.items_out += 1;
        self.last_emit = self.t;
    }

    fn close_frame(&mut self, out: &mut Vec<PoseEstimate>) {
        self.frame_open = None;
        let t_last = self.frame.iter().map(|e| e.t).max().unwrap_or(self.t);
        self.propagate_to(t_last.max(self.t), None);
        let focal = self.camera.focal();
        let r_up_t = self
            .reference
            .q
            .to_rotation_matrix()
            .into_inner()
            .transpose();
        let p_up = self.reference.p;
        self.matched.clear();
        self.bound.clear();
        // Against a known map the filter localises on the shared map's estimates.
        let own = (self.filter.own_landmarks() || self.filter.immature_observations())
            && !self.map.has_known();
        for e in &self.frame {
            let index = self.map.bind(e.id, e.t, e.uv, &e.r, &e.p, focal);
            self.bound.push(index);
            let Some((i, l)) = index.and_then(|i| Some((i, self.map.landmark(i)?))) else {
                continue;
            };
            let Some((serial, known)) = self.map.slot_info(i) else {
                continue;
            };
            if l.mature || (own && !known) {
                self.matched.push(MatchedObservation {
                    uv: e.uv,
                    px: e.px,
                    world: l.world,
                    world_cov: l.world_cov,
                    rel_r: r_up_t * e.r,
                    rel_p: r_up_t * (e.p - p_up),
                    slot: (!known).then_some(LandmarkSlot {
                        index: i as u32,
                        serial,
                    }),
                    mature: l.mature,
                });
            }
        }
        let dt = (self.t - self.last_update).as_secs_f64();
        self.filter.update(&self.matched, dt);
        self.last_update = self.t;
        if !self.matched.is_empty() {
            self.vio.updates += 1;
            self.vio.matched += self.matched.len() as u64;
        }
        let (post, post_cov) = self.filter.estimate();
        self.reference = post;
        // Refine the map with the posterior pose, moved to each observation's time, and (with
        // `pose_uncertainty`) its covariance: the rotation error turned into the observing
        // camera's frame, `δθ_j = ΔR_jᵀ δθ` (the `[Δp]× δθ` position term is left out: Δp is
        // a frame's motion, ≤ 2 cm).
        let r_post = post.q.to_rotation_matrix().into_inner();
        let with_cov = self.params.map.pose_uncertainty;
        for (e, index) in self.frame.iter().zip(&self.bound) {
            let Some(i) = *index else { continue };
            let rel_r = r_up_t * e.r;
            let rel_p = r_up_t * (e.p - p_up);
            let r = r_post * rel_r;
            let p = post.p + r_post * rel_p;
            if with_cov {
                let mut t = Matrix6::identity();
                t.fixed_view_mut::<3, 3>(3, 3).copy_from(&rel_r.transpose());
                let cov = t * post_cov * t.transpose();
                self.map
                    .refine_uncertain(i, e.t, e.uv, &r, &p, Some(&cov), focal);
            } else {
                self.map.refine(i, e.t, e.uv, &r, &p, focal);
            }
        }
        self.map.expire(self.t);
        let n = self.matched.len();
        self.frame.clear();
        self.emit(n, out);
    }

    fn maybe_close(&mut self, t: Timestamp, out: &mut Vec<PoseEstimate>) {
        if let Some(open) = self.frame_open {
            if t >= open + self.params.frame_period {
                self.close_frame(out);
            }
        }
    }

    fn on_track(&mut self, u: &TrackUpdate) {
        if !self.params.use_features
            || u.t < self.t
            || !self.camera.contains(u.x, u.y, self.params.border_px)
        {
            self.vio.track_updates_ignored += 1;
            return;
        }
        // Reference pose at the update's time (≥ the filter's time: IMU wins ties).
        let mut at = self.reference;
        if let Some((a, g)) = self.held {
            at.propagate(&a, &g, (u.t - self.t).as_secs_f64(), &self.g_w);
        }
        let entry = FrameEntry {
            id: u.id,
            t: u.t,
            uv: self.camera.normalize(u.x, u.y),
            px: (u.x, u.y),
            r: at.q.to_rotation_matrix().into_inner(),
            p: at.p,
        };
        if let Some(e) = self.frame.iter_mut().find(|e| e.id == u.id) {
            *e = entry;
        } else if self.frame.len() < self.params.max_frame {
            self.frame.push(entry);
        } else {
            self.vio.track_updates_ignored += 1;
            return;
        }
        self.vio.track_updates += 1;
        self.frame_open.get_or_insert(u.t);
    }
}

impl<F: VioFilter> Stage for VioStage<F> {
    type In = VioInput;
    type Out = PoseEstimate;

    fn process(&mut self, input: &[VioInput], out: &mut Vec<PoseEstimate>) {
        for item in input {
            self.stats.items_in += 1;
            let t = item.time();
            if t >= self.t {
                self.maybe_close(t, out);
            }
            match item {
                VioInput::Imu(s) => {
                    if s.t < self.t {
                        // Before the start (or out of order): only remembered as the held reading.
                        self.held = Some((s.accel, s.gyro));
                        continue;
                    }
                    let reading = self
                        .held
                        .map(|(a, g)| ((a + s.accel) * 0.5, (g + s.gyro) * 0.5));
                    self.propagate_to(s.t, reading);
                    self.held = Some((s.accel, s.gyro));
                    self.vio.imu_samples += 1;
                    if self.frame_open.is_none()
                        && self.t >= self.last_emit + self.params.pose_period
                    {
                        let dt = (self.t - self.last_update).as_secs_f64();
                        self.filter.update(&[], dt);
                        self.last_update = self.t;
                        self.emit(0, out);
                    }
                }
                VioInput::Track(u) => self.on_track(u),
            }
        }
    }

    fn flush(&mut self, out: &mut Vec<PoseEstimate>) {
        if self.frame_open.is_some() {
            self.close_frame(out);
        }
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        self.filter.name()
    }
}
