//! The landmark map shared by the visual-inertial estimators: landmarks initialised from feature
//! tracks in anchored inverse depth, refined by a small EKF each, matured, re-identified when a
//! corner is re-detected under a new track id, and evicted when the store is full. `no_std`,
//! fixed capacity, no allocation after construction.
//!
//! # What the shared map is for
//!
//! Data association for every estimator (track → landmark slot, re-identification of revisited
//! landmarks) and, for the EKF baseline and for localisation, the landmark estimates
//! themselves: one set of landmarks refined with the estimator's posterior mean pose after each
//! update (the "map-mean" approximation), whose uncertainty (3×3 world covariance) is handed to
//! the estimators with each match. Pose–map correlations are not represented, which is why the
//! particle filter, whose particles all share such a map's errors, diverged in SLAM (130–240 m).
//! The particle filter therefore keeps its own landmark estimates per particle (FastSLAM, paper
//! 001 §2.2.3 eq. 2.8; [`pf::slam`](super::pf::slam)), keyed by this map's slots and serials
//! ([`LandmarkMap::slot_info`]).
//!
//! # A landmark
//!
//! Anchored inverse depth (Civera et al. 2008, with the anchor frame fixed): the camera pose
//! `(R_a, p_a)` of the first observation and `x = (α, β, ρ)` with the point at
//! `p_a + R_a (α, β, 1)ᵀ / ρ`. The first observation gives `α, β` (normalised coordinates) and a
//! prior `ρ = 1 / initial_depth` with a wide `σ_ρ`, so a landmark exists from its first sight
//! and converges as parallax accrues. The measurement of a camera at `(R, p)` is, up to the scale
//! the projection removes, `h = R_ca (α, β, 1)ᵀ + ρ t_ca` with `R_ca = Rᵀ R_a`,
//! `t_ca = Rᵀ (p_a − p)`: linear in `x`, so its Jacobian is `[R_ca e_x, R_ca e_y, t_ca]` through
//! the pinhole. A landmark is **mature** (used by the estimators) once its relative depth
//! uncertainty `σ_ρ / ρ` falls below `mature_relative_sigma` after `min_observations`.
//!
//! # Tracks and re-identification
//!
//! The tracker numbers tracks; a corner lost and found again gets a new id. A new id is first
//! matched against the mature landmarks: projected with the current pose, the nearest within
//! `association_gate_px` wins if the second nearest is at least `ambiguity_ratio` times farther
//! and no live track updated within `handover` holds it (a landmark whose track went quiet is
//! handed over: the corner was lost and found again before the old track timed out). That is how a revisited place is recognised and drift is
//! pulled back (SLAM rather than odometry). Otherwise the track starts a new landmark. A track
//! not updated for `track_timeout` releases its landmark; a landmark whose updates are mostly
//! rejected by the innovation gate (a wrong association, an outlier track) is deleted.

use alloc::vec::Vec;

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix6, Vector2, Vector3};

use crate::event::{TimeDelta, Timestamp};
use crate::params::ParamError;

/// Parameters of the [`LandmarkMap`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapParams {
    /// Landmarks held at most. Default 1024.
    pub capacity: usize,
    /// Live tracks held at most. Default 256.
    pub max_tracks: usize,
    /// Depth prior of a new landmark, m. Default 3 (the middle of a 10 m room).
    pub initial_depth: f64,
    /// Standard deviation of the inverse-depth prior, 1/m. Default 0.5 (depths from 0.8 m to
    /// infinity within 2σ).
    pub inverse_depth_sigma: f64,
    /// Measurement noise of a track position for landmark refinement, pixels (tracker noise
    /// plus pose uncertainty). Default 1.5.
    pub observation_sigma_px: f64,
    /// A landmark matures when `σ_ρ / ρ` is below this. Default 0.03.
    pub mature_relative_sigma: f64,
    /// ... and it has been observed this often. Default 5.
    pub min_observations: u32,
    /// A track not updated for this long releases its landmark. Default 100 ms.
    pub track_timeout: TimeDelta,
    /// Largest reprojection distance of a re-identification, pixels. Default 4.
    pub association_gate_px: f64,
    /// The second-best candidate must be this many times farther than the best. Default 2.
    pub ambiguity_ratio: f64,
    /// A landmark bound to a track not updated for this long can be re-identified by a new
    /// track (the old track lost the corner; it would only time out after `track_timeout`).
    /// Default 30 ms: three periods of a 100 Hz tracker.
    pub handover: TimeDelta,
    /// Track stitching: a new track is also matched against the **immature** landmarks seen
    /// within this long (projected from their current estimate), with the same gate, ratio
    /// test and handover as the mature ones, so that a corner lost by the tracker and found
    /// again under a new id goes on observing its landmark instead of starting another. The
    /// event front end's tracks are short (paper 002's tracker forgets a corner within tens of
    /// milliseconds; median 3 updates on the flights), so each landmark sees too few clones
    /// for the MSCKF. Zero (the default): off, only mature landmarks are re-identified.
    pub stitch_window: TimeDelta,
    /// Innovation gate of a refinement (χ², 2 dof). Default 13.8 (99.9 %).
    pub gate_chi2: f64,
    /// Stop refining a landmark once it is mature (it is still gated, to catch wrong
    /// associations). Default `false`: freezing makes a mature landmark anchor the poses that
    /// see it, but it freezes its error at maturity too (σ_ρ/ρ = 3 %, about 12 cm at 4 m);
    /// on the tuning flights the EKF's SLAM error was 1.41 m frozen and 0.50 m refined
    /// (`FREEZE=0|1 DUR=30 cargo run --release --example vio_tune -- ekf`). Known landmarks
    /// ([`LandmarkMap::insert_known`]) are never refined either way.
    pub freeze_mature: bool,
    /// Refine landmarks with the estimator's pose uncertainty added to the pixel noise
    /// ([`LandmarkMap::refine_uncertain`]; used by the VIO front end). Default `true`.
    pub pose_uncertainty: bool,
    /// Standard deviation added to every landmark's world position for the estimators, m:
    /// the anchor pose's own error, which the landmark filter (conditioned on the pose) does
    /// not carry. Default 0.01.
    pub anchor_sigma: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            capacity: 1024,
            max_tracks: 256,
            initial_depth: 3.0,
            inverse_depth_sigma: 0.5,
            observation_sigma_px: 1.5,
            mature_relative_sigma: 0.03,
            min_observations: 5,
            track_timeout: TimeDelta::from_millis(100),
            association_gate_px: 4.0,
            ambiguity_ratio: 2.0,
            handover: TimeDelta::from_millis(30),
            stitch_window: TimeDelta(0),
            gate_chi2: 13.8,
            freeze_mature: false,
            pose_uncertainty: true,
            anchor_sigma: 0.01,
        }
    }
}

impl MapParams {
    /// The map for tracks from the event front end ([`crate::estimate::events`]): the
    /// defaults with track stitching over 50 ms ([`stitch_window`](Self::stitch_window)) and
    /// a 1 ms handover (a corner lost by the tracker and re-detected under a new id usually
    /// appears while its old track is still within the 30 ms default: the old track is then
    /// released and the new one goes on observing the landmark; should the old one update
    /// again, it is bound anew the same way).
    ///
    /// Chosen on the tuning flights 1001–1010 (30 s, `cargo run --release --example vio_eval
    /// -- --from-events --tuning --only 64,msckf`, with `VIO_MAP_STITCH_MS=50
    /// VIO_MAP_HANDOVER_MS=1`): PF N = 64 position RMSE 39.8 ± 19.6 → 25.2 ± 10.9 cm,
    /// orientation 6.5° → 3.0°; MSCKF-EKF 37.0 ± 15.7 → 25.8 ± 11.9 cm. On the 10 s tuning
    /// runs the new landmarks fell from ≈ 5 000 to ≈ 2 000 per flight. Not the default of the
    /// feature-level tracks: there the same setting made the MSCKF-EKF worse on the tuning
    /// flights (10.11 ± 2.42 → 12.50 ± 3.38 cm), because the simulator's tracks already last
    /// (exponential lifetimes, mean 1 s) and a lost one is found again after a real gap.
    pub fn for_event_tracks() -> Self {
        MapParams {
            stitch_window: TimeDelta::from_millis(50),
            handover: TimeDelta::from_millis(1),
            ..MapParams::default()
        }
    }

    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        let err = |p, v: f64, e| Err(ParamError::new("map", p, v, e));
        if self.capacity == 0 || self.max_tracks == 0 || self.max_tracks > self.capacity {
            return err("capacity", self.capacity as f64, "≥ max_tracks > 0");
        }
        for (name, v) in [
            ("initial_depth", self.initial_depth),
            ("inverse_depth_sigma", self.inverse_depth_sigma),
            ("observation_sigma_px", self.observation_sigma_px),
            ("mature_relative_sigma", self.mature_relative_sigma),
            ("association_gate_px", self.association_gate_px),
            ("gate_chi2", self.gate_chi2),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return err(name, v, "> 0");
            }
        }
        if !(self.anchor_sigma >= 0.0 && self.anchor_sigma.is_finite()) {
            return err("anchor_sigma", self.anchor_sigma, "≥ 0");
        }
        if self.ambiguity_ratio.is_nan() || self.ambiguity_ratio < 1.0 {
            return err("ambiguity_ratio", self.ambiguity_ratio, "≥ 1");
        }
        if self.stitch_window.as_micros() < 0 {
            return err(
                "stitch_window_us",
                self.stitch_window.as_micros() as f64,
                "≥ 0",
            );
        }
        if !self.handover.is_positive() {
            return err("handover_us", self.handover.as_micros() as f64, "> 0");
        }
        if !self.track_timeout.is_positive() {
            return err(
                "track_timeout_us",
                self.track_timeout.as_micros() as f64,
                "> 0",
            );
        }
        Ok(())
    }
}

/// What the estimators see of a landmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandmarkView {
    /// Position in the world, m.
    pub world: Vector3<f64>,
    /// Covariance of `world`, m².
    pub world_cov: Matrix3<f64>,
    /// Usable by the estimators.
    pub mature: bool,
    /// Observations accepted so far.
    pub observations: u32,
}

#[derive(Clone, Copy, Debug)]
struct Landmark {
    anchor_r: Matrix3<f64>,
    anchor_p: Vector3<f64>,
    x: Vector3<f64>,
    cov: Matrix3<f64>,
    view: LandmarkView,
    rejected: u32,
    bound: bool,
    alive: bool,
    /// From a known map: never refined.
    known: bool,
    last_seen: Timestamp,
    /// Creation number: distinguishes the landmarks that have held this slot.
    serial: u32,
}

#[derive(Clone, Copy, Debug)]
struct TrackSlot {
    id: u32,
    /// Index into `landmarks`, or `NONE` for a track whose landmark was deleted.
    landmark: u32,
    last_t: Timestamp,
}

const NONE: u32 = u32::MAX;

/// Counts of what the map did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MapStats {
    /// Landmarks created.
    pub created: u64,
    /// New tracks matched to an existing landmark.
    pub reidentified: u64,
    /// Refinements rejected by the innovation gate.
    pub rejected: u64,
    /// Landmarks deleted as inconsistent.
    pub deleted: u64,
    /// Landmarks evicted to make room.
    pub evicted: u64,
}

/// The shared landmark map. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct LandmarkMap {
    params: MapParams,
    landmarks: Vec<Landmark>,
    tracks: Vec<TrackSlot>,
    stats: MapStats,
    next_serial: u32,
    known: usize,
}

impl LandmarkMap {
    /// An empty map; fails if `params` are out of range.
    pub fn new(params: MapParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(LandmarkMap {
            landmarks: Vec::with_capacity(params.capacity),
            tracks: Vec::with_capacity(params.max_tracks),
            params,
            stats: MapStats::default(),
            next_serial: 0,
            known: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &MapParams {
        &self.params
    }

    /// Counts so far.
    pub fn stats(&self) -> MapStats {
        self.stats
    }

    /// Landmark `index`, if it exists.
    pub fn landmark(&self, index: usize) -> Option<&LandmarkView> {
        self.landmarks
            .get(index)
            .filter(|l| l.alive)
            .map(|l| &l.view)
    }

    /// `(serial, known)` of the live landmark in slot `index`: the serial changes whenever the
    /// slot is given to a new landmark (so that per-particle copies of a slot can tell a new
    /// landmark from the one they hold); `known` marks landmarks of a known map.
    pub fn slot_info(&self, index: usize) -> Option<(u32, bool)> {
        self.landmarks
            .get(index)
            .filter(|l| l.alive)
            .map(|l| (l.serial, l.known))
    }

    /// `true` if landmarks of a known map were inserted (localisation).
    pub fn has_known(&self) -> bool {
        self.known > 0
    }

    /// Every live landmark.
    pub fn landmarks(&self) -> impl Iterator<Item = &LandmarkView> {
        self.landmarks.iter().filter(|l| l.alive).map(|l| &l.view)
    }

    /// Number of live mature landmarks.
    pub fn mature(&self) -> usize {
        self.landmarks().filter(|l| l.mature).count()
    }

    /// The landmark slot live track `id` is bound to, if the track is live and its landmark
    /// exists (for diagnostics against ground truth).
    pub fn track_binding(&self, id: u32) -> Option<usize> {
        self.tracks
            .iter()
            .find(|s| s.id == id)
            .filter(|s| s.landmark != NONE)
            .map(|s| s.landmark as usize)
    }

    /// Live tracks.
    pub fn live_tracks(&self) -> usize {
        self.tracks.len()
    }

    /// The landmark of track `id` observed at normalised `(u, v)` at time `t` by a camera at
    /// `(r_wc, p_wc)`: the track's landmark if it is known, else a re-identified mature landmark,
    /// else a new one. `None` if the track's landmark was deleted as inconsistent.
    pub fn bind(
        &mut self,
        id: u32,
        t: Timestamp,
        uv: (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        focal: f64,
    ) -> Option<usize> {
        if let Some(slot) = self.tracks.iter_mut().find(|s| s.id == id) {
            slot.last_t = t;
            return (slot.landmark != NONE).then_some(slot.landmark as usize);
        }
        if self.tracks.len() == self.params.max_tracks {
            // Release the stalest track to make room.
            if let Some((i, _)) = self.tracks.iter().enumerate().min_by_key(|(_, s)| s.last_t) {
                self.release(i);
            }
        }
        let index = match self.reidentify(t, uv, r_wc, p_wc, focal) {
            Some(i) => {
                self.stats.reidentified += 1;
                Some(i)
            }
            None => self.create(t, uv, r_wc, p_wc, focal),
        };
        let landmark = index.map_or(NONE, |i| i as u32);
        if let Some(i) = index {
            self.landmarks[i].bound = true;
            self.landmarks[i].last_seen = t;
        }
        self.tracks.push(TrackSlot {
            id,
            landmark,
            last_t: t,
        });
        index
    }

    fn release(&mut self, slot: usize) {
        let s = self.tracks.swap_remove(slot);
        if let Some(l) = self.landmarks.get_mut(s.landmark as usize) {
            l.bound = false;
        }
    }

    /// Adds a known landmark (localisation against a known map): mature from the start, at
    /// `world` with isotropic standard deviation `sigma` (m), never refined (whatever
    /// `freeze_mature`). New tracks are bound to it by re-identification. `None` if the store
    /// is full.
    pub fn insert_known(&mut self, world: Vector3<f64>, sigma: f64) -> Option<usize> {
        if self.landmarks.len() >= self.params.capacity {
            return None;
        }
        // An anchor one metre "behind" the point along −z, so the inverse-depth form holds it.
        let anchor_p = world - Vector3::z();
        let cov =
            Matrix3::from_diagonal(&Vector3::new(sigma * sigma, sigma * sigma, sigma * sigma));
        self.landmarks.push(Landmark {
            anchor_r: Matrix3::identity(),
            anchor_p,
            x: Vector3::new(0.0, 0.0, 1.0),
            cov,
            view: LandmarkView {
                world,
                world_cov: cov,
                mature: true,
                observations: self.params.min_observations,
            },
            rejected: 0,
            bound: false,
            alive: true,
            known: true,
            last_seen: Timestamp::MIN,
            serial: self.next_serial,
        });
        self.next_serial = self.next_serial.wrapping_add(1);
        self.known += 1;
        Some(self.landmarks.len() - 1)
    }

    /// Releases every track not updated since `now − track_timeout`.
    pub fn expire(&mut self, now: Timestamp) {
        let oldest = now - self.params.track_timeout;
        let mut i = 0;
        while i < self.tracks.len() {
            if self.tracks[i].last_t < oldest {
                self.release(i);
            } else {
                i += 1;
            }
        }
    }

    /// The mature landmark (or, with [`MapParams::stitch_window`], the recently seen immature
    /// one) a new track observed at `(u, v)` at time `t` re-identifies, if any.
    ///
    /// Every mature landmark is ranked, bound ones included: a corner that is re-detected
    /// while the track that lost it has not yet timed out is nearest to its own landmark, and
    /// leaving that landmark out of the ranking made the nearest *other* corner win (a wrong
    /// association pulling that corner's estimate, and the pose, towards this one). The
    /// nearest candidate is accepted if it lies within `association_gate_px`, the second
    /// nearest is `ambiguity_ratio` times farther, and it is either unbound or bound to a track
    /// not updated for `handover` (that track is then released: the corner was lost and found
    /// again under a new id).
    fn reidentify(
        &mut self,
        t: Timestamp,
        (u, v): (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        focal: f64,
    ) -> Option<usize> {
        let gate = self.params.association_gate_px / focal;
        let mut best = (f64::INFINITY, usize::MAX);
        let mut second = f64::INFINITY;
        let rt = r_wc.transpose();
        let stitch = self.params.stitch_window.as_micros() > 0;
        let recent = t - self.params.stitch_window;
        for (i, l) in self.landmarks.iter().enumerate() {
            let candidate = l.view.mature || (stitch && l.last_seen >= recent);
            if !(l.alive && candidate) {
                continue;
            }
            let pc = rt * (l.view.world - p_wc);
            if pc.z < 0.05 {
                continue;
            }
            let (du, dv) = (pc.x / pc.z - u, pc.y / pc.z - v);
            let d = libm::sqrt(du * du + dv * dv);
            if d < best.0 {
                second = best.0;
                best = (d, i);
            } else if d < second {
                second = d;
            }
        }
        if !(best.0 <= gate && second >= best.0 * self.params.ambiguity_ratio) {
            return None;
        }
        let index = best.1;
        if self.landmarks[index].bound {
            let stale = t - self.params.handover;
            let holder = self
                .tracks
                .iter()
                .position(|s| s.landmark == index as u32)?;
            if self.tracks[holder].last_t >= stale {
                return None; // a live track holds it
            }
            self.release(holder);
        }
        Some(index)
    }

    fn create(
        &mut self,
        t: Timestamp,
        (u, v): (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        focal: f64,
    ) -> Option<usize> {
        let p = &self.params;
        let sn = p.observation_sigma_px / focal;
        let rho = 1.0 / p.initial_depth;
        let mut lm = Landmark {
            anchor_r: *r_wc,
            anchor_p: *p_wc,
            x: Vector3::new(u, v, rho),
            cov: Matrix3::from_diagonal(&Vector3::new(
                sn * sn,
                sn * sn,
                p.inverse_depth_sigma * p.inverse_depth_sigma,
            )),
            view: LandmarkView {
                world: Vector3::zeros(),
                world_cov: Matrix3::zeros(),
                mature: false,
                observations: 1,
            },
            rejected: 0,
            bound: false,
            alive: true,
            known: false,
            last_seen: t,
            serial: self.next_serial,
        };
        self.next_serial = self.next_serial.wrapping_add(1);
        lm.refresh_world(p.anchor_sigma);
        self.stats.created += 1;
        if let Some(i) = self.landmarks.iter().position(|l| !l.alive) {
            self.landmarks[i] = lm;
            return Some(i);
        }
        if self.landmarks.len() < self.params.capacity {
            self.landmarks.push(lm);
            return Some(self.landmarks.len() - 1);
        }
        // Evict the unbound landmark seen longest ago, immature ones first.
        let victim = self
            .landmarks
            .iter()
            .enumerate()
            .filter(|(_, l)| !l.bound)
            .min_by_key(|(_, l)| (l.view.mature, l.last_seen))
            .map(|(i, _)| i)?;
        self.stats.evicted += 1;
        self.landmarks[victim] = lm;
        Some(victim)
    }

    /// Refines landmark `index` with the normalised observation `(u, v)` of a camera at
    /// `(r_wc, p_wc)` (an EKF update on the anchored inverse depth, innovation-gated). Returns
    /// `false` if the update was rejected or the landmark does not exist.
    pub fn refine(
        &mut self,
        index: usize,
        t: Timestamp,
        uv: (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        focal: f64,
    ) -> bool {
        self.refine_uncertain(index, t, uv, r_wc, p_wc, None, focal)
    }

    /// [`refine`](Self::refine) from an uncertain camera pose: `pose_cov` is the covariance
    /// of `(δp, δθ)` of the observing camera (world position, m²; camera-frame rotation
    /// error `R = R̂ Exp(δθ)`, rad²). Its projection `J Σ Jᵀ` through the camera Jacobian
    /// (`∂x_c/∂δp = −R̂ᵀ`, `∂x_c/∂δθ = [x_c]×`) is added to the pixel noise of the
    /// refinement, so that a landmark refined with an estimated pose does not become more
    /// certain than the poses that observed it (which made the landmark filters, and through
    /// them the estimators, overconfident: the EKF's pose NEES was 10⁴–10⁵).
    #[allow(clippy::too_many_arguments)]
    pub fn refine_uncertain(
        &mut self,
        index: usize,
        t: Timestamp,
        (u, v): (f64, f64),
        r_wc: &Matrix3<f64>,
        p_wc: &Vector3<f64>,
        pose_cov: Option<&Matrix6<f64>>,
        focal: f64,
    ) -> bool {
        let params = self.params;
        let Some(l) = self.landmarks.get_mut(index).filter(|l| l.alive) else {
            return false;
        };
        l.last_seen = t;
        let rt = r_wc.transpose();
        let r_ca = rt * l.anchor_r;
        let t_ca = rt * (l.anchor_p - p_wc);
        let m = Vector3::new(l.x.x, l.x.y, 1.0);
        let h = r_ca * m + t_ca * l.x.z;
        if h.z < 1e-6 {
            return self.reject(index);
        }
        let iz = 1.0 / h.z;
        let jp = Matrix2x3::new(iz, 0.0, -h.x * iz * iz, 0.0, iz, -h.y * iz * iz);
        let jx = Matrix3::from_columns(&[r_ca.column(0).into(), r_ca.column(1).into(), t_ca]);
        let hm = jp * jx;
        let sigma = params.observation_sigma_px / focal;
        let mut r_noise = Matrix2::identity() * (sigma * sigma);
        if let Some(pc) = pose_cov {
            // h = ρ x_c, so ∂π/∂x_c = ρ·jp and ρ [x_c]× = [h]×.
            let mut jpose = nalgebra::Matrix2x6::zeros();
            jpose
                .fixed_view_mut::<2, 3>(0, 0)
                .copy_from(&(jp * (-rt) * l.x.z));
            jpose
                .fixed_view_mut::<2, 3>(0, 3)
                .copy_from(&(jp * h.cross_matrix()));
            r_noise += jpose * pc * jpose.transpose();
        }
        let s = hm * l.cov * hm.transpose() + r_noise;
        let Some(s_inv) = s.try_inverse() else {
            return self.reject(index);
        };
        let nu = Vector2::new(u - h.x * iz, v - h.y * iz);
        let d2 = (nu.transpose() * s_inv * nu)[0];
        if d2.is_nan() || d2 > params.gate_chi2 {
            return self.reject(index);
        }
        if l.view.mature && (params.freeze_mature || l.known) {
            l.view.observations += 1;
            return true;
        }
        let k = l.cov * hm.transpose() * s_inv;
        l.x += k * nu;
        let i_kh = Matrix3::identity() - k * hm;
        // Joseph form: stays symmetric positive definite.
        l.cov = i_kh * l.cov * i_kh.transpose() + k * r_noise * k.transpose();
        if l.x.z < 1e-3 {
            l.x.z = 1e-3; // beyond 1 km: keep the point finite, it stays immature
        }
        l.view.observations += 1;
        l.refresh_world(params.anchor_sigma);
        let rel = libm::sqrt(l.cov[(2, 2)].max(0.0)) / l.x.z;
        if rel < params.mature_relative_sigma && l.view.observations >= params.min_observations {
            l.view.mature = true;
        }
        true
    }

    fn reject(&mut self, index: usize) -> bool {
        self.stats.rejected += 1;
        let l = &mut self.landmarks[index];
        l.rejected += 1;
        if l.rejected >= 3 && l.rejected * 2 > l.view.observations {
            l.alive = false;
            l.bound = false;
            self.stats.deleted += 1;
            for s in self
                .tracks
                .iter_mut()
                .filter(|s| s.landmark == index as u32)
            {
                s.landmark = NONE;
            }
        }
        false
    }
}

impl Landmark {
    fn refresh_world(&mut self, anchor_sigma: f64) {
        let rho = self.x.z;
        let m = Vector3::new(self.x.x, self.x.y, 1.0);
        self.view.world = self.anchor_p + self.anchor_r * m / rho;
        let j = Matrix3::from_columns(&[
            self.anchor_r.column(0) / rho,
            self.anchor_r.column(1) / rho,
            -(self.anchor_r * m) / (rho * rho),
        ]);
        self.view.world_cov =
            j * self.cov * j.transpose() + Matrix3::identity() * (anchor_sigma * anchor_sigma);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn look(p: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        // Camera looking along world +y: cam z = world y, cam x = world x, cam y = world −z.
        let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        (r, p)
    }

    fn obs(r: &Matrix3<f64>, p: &Vector3<f64>, x: &Vector3<f64>) -> (f64, f64) {
        let c = r.transpose() * (x - p);
        (c.x / c.z, c.y / c.z)
    }

    #[test]
    fn a_landmark_converges_to_its_point_with_parallax_and_matures() {
        for freeze in [true, false] {
            let mut map = LandmarkMap::new(MapParams {
                freeze_mature: freeze,
                ..MapParams::default()
            })
            .unwrap();
            let x = Vector3::new(0.5, 4.0, 1.2);
            let mut idx = None;
            for k in 0..40 {
                let (r, p) = look(Vector3::new(0.02 * k as f64, 0.0, 1.0));
                let t = Timestamp(k * 10_000);
                let uv = obs(&r, &p, &x);
                let i = map.bind(7, t, uv, &r, &p, 200.0).unwrap();
                if k > 0 {
                    assert!(map.refine(i, t, uv, &r, &p, 200.0));
                }
                idx = Some(i);
            }
            let l = map.landmark(idx.unwrap()).unwrap();
            assert!(l.mature, "{l:?}");
            assert!(l.world_cov[(0, 0)] >= 0.01 * 0.01, "anchor term");
            let err = (l.world - x).norm();
            let sd = l.world_cov.trace().sqrt();
            assert!(err < 3.0 * sd, "{err} vs σ {sd}");
            if freeze {
                // Frozen at maturity: about 3 % of the 4 m depth.
                assert!(sd < 0.2, "{sd}");
            } else {
                assert!(err < 0.01 && sd < 0.1, "{err} {sd}");
            }
        }
    }

    #[test]
    fn a_new_track_on_a_mature_landmark_is_reidentified_and_gated() {
        let mut map = LandmarkMap::new(MapParams::default()).unwrap();
        let x = Vector3::new(0.5, 4.0, 1.2);
        let other = Vector3::new(-1.0, 5.0, 0.5);
        for k in 0..40 {
            let (r, p) = look(Vector3::new(0.02 * k as f64, 0.0, 1.0));
            let t = Timestamp(k * 10_000);
            for (id, pt) in [(1, &x), (2, &other)] {
                let uv = obs(&r, &p, pt);
                let i = map.bind(id, t, uv, &r, &p, 200.0).unwrap();
                map.refine(i, t, uv, &r, &p, 200.0);
            }
        }
        assert_eq!(map.mature(), 2);
        map.expire(Timestamp(10_000_000));
        assert_eq!(map.live_tracks(), 0);
        let (r, p) = look(Vector3::new(0.3, 0.5, 1.0));
        let before = map.stats().created;
        let i = map
            .bind(99, Timestamp(10_000_001), obs(&r, &p, &x), &r, &p, 200.0)
            .unwrap();
        assert_eq!(map.stats().created, before, "re-identified, not created");
        assert_eq!(map.stats().reidentified, 1);
        assert!((map.landmark(i).unwrap().world - x).norm() < 0.02);
        // An observation far off is rejected by the gate.
        let (u, v) = obs(&r, &p, &x);
        assert!(!map.refine(i, Timestamp(10_000_002), (u + 0.2, v), &r, &p, 200.0));
    }

    #[test]
    fn a_corner_found_again_before_its_old_track_times_out_gets_its_own_landmark_back() {
        // Two corners 3 cm apart at 4 m (1.5 px): inside each other's re-identification gate.
        let mut map = LandmarkMap::new(MapParams::default()).unwrap();
        let a = Vector3::new(0.5, 4.0, 1.2);
        let b = Vector3::new(0.53, 4.0, 1.2);
        let (mut ia, mut ib) = (0, 0);
        for k in 0..60 {
            let (r, p) = look(Vector3::new(0.02 * k as f64, 0.0, 1.0));
            let t = Timestamp(k * 10_000);
            let uv = obs(&r, &p, &a);
            ia = map.bind(1, t, uv, &r, &p, 200.0).unwrap();
            map.refine(ia, t, uv, &r, &p, 200.0);
            if k < 50 {
                let uv = obs(&r, &p, &b);
                ib = map.bind(2, t, uv, &r, &p, 200.0).unwrap();
                map.refine(ib, t, uv, &r, &p, 200.0);
            }
        }
        assert_ne!(ia, ib);
        assert_eq!(map.mature(), 2);
        // Track 2 (on b) times out; track 1 (on a, last update at 590 ms) has not yet.
        map.expire(Timestamp(605_000));
        assert_eq!(map.live_tracks(), 1);
        // Track 1 lost a at 590 ms; a new track finds it at 640 ms. Leaving a out of the
        // ranking because track 1 still held it made b, 1.5 px away, win.
        let (r, p) = look(Vector3::new(1.2, 0.0, 1.0));
        let got = map.bind(3, Timestamp(640_000), obs(&r, &p, &a), &r, &p, 200.0);
        assert_eq!(
            got,
            Some(ia),
            "re-identified as its own landmark, not b ({ib})"
        );
        assert_eq!(map.track_binding(3), Some(ia));
        assert_eq!(map.track_binding(1), None, "the stale track was released");
        // A second new track on a while track 3 is fresh: a new landmark, not b or a.
        let created = map.stats().created;
        let got = map.bind(4, Timestamp(645_000), obs(&r, &p, &a), &r, &p, 200.0);
        assert!(got != Some(ia) && got != Some(ib), "{got:?}");
        assert_eq!(map.stats().created, created + 1);
    }

    #[test]
    fn stitching_binds_a_new_track_to_the_recent_immature_landmark_of_its_corner() {
        // A corner tracked for 30 ms (immature: 4 observations, little parallax), lost, and
        // found again under a new id 20 ms later; a second corner 40 px away.
        let x = Vector3::new(0.5, 4.0, 1.2);
        let other = Vector3::new(1.3, 4.0, 1.2);
        let run = |params: MapParams, gap_ms: i64| {
            let mut map = LandmarkMap::new(params).unwrap();
            let mut first = 0;
            for k in 0..4 {
                let (r, p) = look(Vector3::new(0.002 * k as f64, 0.0, 1.0));
                let t = Timestamp(k * 10_000);
                for (id, pt) in [(1, &x), (2, &other)] {
                    let uv = obs(&r, &p, pt);
                    let i = map.bind(id, t, uv, &r, &p, 200.0).unwrap();
                    map.refine(i, t, uv, &r, &p, 200.0);
                    if id == 1 {
                        first = i;
                    }
                }
            }
            assert_eq!(map.mature(), 0);
            let t = 30_000 + gap_ms * 1000;
            let (r, p) = look(Vector3::new(0.002 * (3 + gap_ms / 10) as f64, 0.0, 1.0));
            let got = map.bind(3, Timestamp(t), obs(&r, &p, &x), &r, &p, 200.0);
            (first, got, map.stats())
        };
        // Off (the default): a new landmark.
        let (first, got, stats) = run(MapParams::default(), 20);
        assert_ne!(got, Some(first));
        assert_eq!((stats.created, stats.reidentified), (3, 0));
        // The event front end's map: the same landmark, the old track released.
        let (first, got, stats) = run(MapParams::for_event_tracks(), 20);
        assert_eq!(got, Some(first));
        assert_eq!((stats.created, stats.reidentified), (2, 1));
        // Beyond the window: a new landmark again.
        let (first, got, _) = run(MapParams::for_event_tracks(), 60);
        assert_ne!(got, Some(first));
        // With the default 30 ms handover the old track, updated 20 ms ago, still holds it.
        let held = MapParams {
            handover: TimeDelta::from_millis(30),
            ..MapParams::for_event_tracks()
        };
        let (first, got, _) = run(held, 20);
        assert_ne!(got, Some(first));
        // A negative window is an error.
        let bad = MapParams {
            stitch_window: TimeDelta(-1),
            ..MapParams::default()
        };
        assert!(LandmarkMap::new(bad).is_err());
    }

    #[test]
    fn pose_uncertainty_slows_the_refinement_of_a_landmark() {
        // The same observations from a pose known to 0 and to 5 cm / 1°: the second landmark
        // must stay less certain (its covariance is not conditioned on an exact pose).
        let x = Vector3::new(0.5, 4.0, 1.2);
        let mut pose_cov = Matrix6::zeros();
        for k in 0..3 {
            pose_cov[(k, k)] = 0.05 * 0.05;
            pose_cov[(k + 3, k + 3)] = 1f64.to_radians().powi(2);
        }
        let mut sd = [0.0; 2];
        for (n, cov) in [None, Some(&pose_cov)].into_iter().enumerate() {
            let mut map = LandmarkMap::new(MapParams::default()).unwrap();
            let mut i = 0;
            for k in 0..40 {
                let (r, p) = look(Vector3::new(0.02 * k as f64, 0.0, 1.0));
                let t = Timestamp(k * 10_000);
                let uv = obs(&r, &p, &x);
                i = map.bind(7, t, uv, &r, &p, 200.0).unwrap();
                assert!(map.refine_uncertain(i, t, uv, &r, &p, cov, 200.0));
            }
            let l = map.landmark(i).unwrap();
            assert!((l.world - x).norm() < 0.05, "{:?}", l.world);
            sd[n] = l.world_cov.trace().sqrt();
        }
        assert!(sd[1] > 2.0 * sd[0], "{sd:?}");
    }

    #[test]
    fn known_landmarks_are_never_refined() {
        let mut map = LandmarkMap::new(MapParams::default()).unwrap();
        assert!(!map.params().freeze_mature);
        let x = Vector3::new(0.5, 4.0, 1.2);
        let i = map.insert_known(x, 0.002).unwrap();
        let (r, p) = look(Vector3::new(0.1, 0.0, 1.0));
        let (u, v) = obs(&r, &p, &x);
        // Re-identified from a new track, then observed 1 px off (inside the gate) many times.
        assert_eq!(map.bind(3, Timestamp(0), (u, v), &r, &p, 200.0), Some(i));
        for k in 1..20 {
            assert!(map.refine(i, Timestamp(k), (u + 1.0 / 200.0, v), &r, &p, 200.0));
        }
        let l = map.landmark(i).unwrap();
        assert_eq!(l.world, x);
        assert_eq!(l.observations, map.params().min_observations + 19);
    }

    #[test]
    fn the_store_is_bounded() {
        let params = MapParams {
            capacity: 8,
            max_tracks: 4,
            ..MapParams::default()
        };
        let mut map = LandmarkMap::new(params).unwrap();
        let (r, p) = look(Vector3::zeros());
        for id in 0..100u32 {
            let uv = (f64::from(id % 10) * 0.01, 0.0);
            assert!(
                map.bind(id, Timestamp(i64::from(id)), uv, &r, &p, 200.0)
                    .is_some()
            );
            assert!(map.live_tracks() <= 4);
        }
        assert!(map.landmarks().count() <= 8);
        assert!(map.stats().evicted > 0);
        assert!(
            LandmarkMap::new(MapParams {
                gate_chi2: f64::NAN,
                ..MapParams::default()
            })
            .is_err()
        );
    }
}
