//! Simulated drone flights in the warehouse of paper 000 §4.1, with ground truth: a 10 m × 10 m
//! room with 30 high-contrast planar (checkerboard) surfaces ([`warehouse`]), a smooth seeded
//! flight ([`trajectory`]), an IMU with σ_a = 0.01 g, σ_ω = 0.1 °/s and drifting biases
//! ([`imu`]), a 240 × 180 DVS generating events from the rendered surfaces ([`events`]), and a
//! feature-level mode of noisy, finite-lived corner tracks for testing the estimators in
//! isolation ([`tracks`]).
//!
//! ```
//! use evstream::sim::flight::{Flight, FlightConfig};
//! use evstream::event::TimeDelta;
//! let flight = Flight::generate(&FlightConfig {
//!     duration: TimeDelta::from_millis(200),
//!     ..FlightConfig::new(7)
//! });
//! assert_eq!(flight.imu.len(), 41); // 200 Hz, both ends
//! assert!(!flight.tracks.is_empty());
//! ```

pub mod events;
pub mod imu;
pub mod tracks;
pub mod trajectory;
pub mod warehouse;

use alloc::vec::Vec;

use crate::estimate::camera::PinholeCamera;
use crate::estimate::imu::NavState;
use crate::estimate::track::TrackUpdate;
use crate::event::{Event, ImuSample, Pose, TimeDelta, Timestamp};

pub use self::events::DvsModel;
pub use self::imu::{Biases, ImuModel};
pub use self::tracks::TrackModel;
pub use self::trajectory::Trajectory;
pub use self::warehouse::Warehouse;

/// What to simulate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightConfig {
    /// Seed of the flight (trajectory, IMU noise, tracks, events).
    pub seed: u64,
    /// Seed of the warehouse layout. Default 0: one warehouse, many flights.
    pub warehouse_seed: u64,
    /// Length of the flight. Default 30 s.
    pub duration: TimeDelta,
    /// The camera. Default [`PinholeCamera::DVS240`].
    pub camera: PinholeCamera,
    /// The IMU.
    pub imu: ImuModel,
    /// The feature-level tracker.
    pub tracks: TrackModel,
    /// The event sensor.
    pub dvs: DvsModel,
}

impl FlightConfig {
    /// The defaults for flight `seed`.
    pub fn new(seed: u64) -> Self {
        FlightConfig {
            seed,
            warehouse_seed: 0,
            duration: TimeDelta::from_secs(30),
            camera: PinholeCamera::DVS240,
            imu: ImuModel::default(),
            tracks: TrackModel::default(),
            dvs: DvsModel::default(),
        }
    }
}

/// A simulated flight: scene, motion, IMU, tracks and ground truth. Events are generated on
/// demand ([`Flight::events`]): they are many.
#[derive(Clone, Debug)]
pub struct Flight {
    /// What was simulated.
    pub config: FlightConfig,
    /// The scene.
    pub warehouse: Warehouse,
    /// The motion.
    pub trajectory: Trajectory,
    /// IMU samples, from `t = 0`.
    pub imu: Vec<ImuSample>,
    /// True IMU biases at each sample.
    pub biases: Vec<Biases>,
    /// Ground-truth camera poses at the IMU sample times.
    pub groundtruth: Vec<Pose>,
    /// Feature-track updates, sorted by time.
    pub tracks: Vec<TrackUpdate>,
    /// For each track id, the index of the landmark it follows.
    pub track_landmarks: Vec<u32>,
}

impl Flight {
    /// Simulates everything but the events.
    pub fn generate(config: &FlightConfig) -> Self {
        let warehouse = Warehouse::generate(config.warehouse_seed);
        let trajectory = Trajectory::generate(config.seed);
        let start = Timestamp(0);
        let (imu, biases) = imu::simulate(
            &config.imu,
            &trajectory,
            start,
            config.duration,
            config.seed,
        );
        let groundtruth = imu
            .iter()
            .map(|s| Self::pose_of(&trajectory, s.t))
            .collect();
        let (tracks, track_landmarks) = tracks::simulate(
            &warehouse,
            &trajectory,
            &config.camera,
            &config.tracks,
            start,
            config.duration,
            config.seed,
        );
        Flight {
            config: *config,
            warehouse,
            trajectory,
            imu,
            biases,
            groundtruth,
            tracks,
            track_landmarks,
        }
    }

    fn pose_of(trajectory: &Trajectory, t: Timestamp) -> Pose {
        let s = (t - Timestamp(0)).as_secs_f64();
        Pose::new(t, trajectory.position(s, 0), trajectory.orientation(s))
    }

    /// The true camera pose at any time.
    pub fn pose_at(&self, t: Timestamp) -> Pose {
        Self::pose_of(&self.trajectory, t)
    }

    /// The true state at `t` (velocity from the trajectory, biases of the nearest sample).
    pub fn state_at(&self, t: Timestamp) -> NavState {
        let s = (t - Timestamp(0)).as_secs_f64();
        let k = (libm::round(s * self.config.imu.rate_hz).max(0.0) as usize)
            .min(self.biases.len().saturating_sub(1));
        let b = self.biases.get(k).copied().unwrap_or(Biases {
            accel: nalgebra::Vector3::zeros(),
            gyro: nalgebra::Vector3::zeros(),
        });
        NavState {
            p: self.trajectory.position(s, 0),
            v: self.trajectory.position(s, 1),
            q: self.trajectory.orientation(s),
            bg: b.gyro,
            ba: b.accel,
        }
    }

    /// The initial estimate every estimator starts from: the true pose and velocity at `t = 0`,
    /// biases unknown (zero).
    pub fn initial_state(&self) -> NavState {
        NavState {
            bg: nalgebra::Vector3::zeros(),
            ba: nalgebra::Vector3::zeros(),
            ..self.state_at(Timestamp(0))
        }
    }

    /// The DVS events of the flight (sorted by time).
    pub fn events(&self) -> Vec<Event> {
        events::simulate(
            &self.warehouse,
            &self.trajectory,
            &self.config.camera,
            &self.config.dvs,
            Timestamp(0),
            self.config.duration,
            self.config.seed,
        )
    }
}
