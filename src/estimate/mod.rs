//! State estimation from IMU samples and event features: particle filters, Kalman baselines,
//! FastSLAM. `no_std`; randomness from [`crate::rng::SeededRng`].
//!
//! Visual-inertial pose (paper 000): [`imu`] propagation, the [`camera`] model, feature
//! [`track`] inputs and their event front end [`events`] (corners → tracks), the shared landmark [`map`], the [`vio`] front end, the particle filter
//! [`pf`] and its EKF baseline [`ekf`]; [`rotation`] estimates a pure rotation from tracks,
//! [`cmax`] the angular velocity from events by contrast maximisation. Planar SLAM (paper 003):
//! [`fastslam`].

pub mod camera;
pub mod cmax;
pub mod ekf;
pub mod events;
pub mod fastslam;
pub mod imu;
pub mod map;
pub mod pf;
pub mod rotation;
pub mod track;
pub mod vio;
