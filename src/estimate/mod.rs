//! State estimation from IMU samples and event features: particle filters, Kalman baselines,
//! FastSLAM. `no_std`; randomness from [`crate::rng::SeededRng`].

pub mod fastslam;
