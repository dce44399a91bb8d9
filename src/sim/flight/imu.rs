//! The simulated IMU of paper 000 §4.1: an MPU-6050-class unit with white noise
//! σ_a = 0.01 g and σ_ω = 0.1 °/s per sample and slowly drifting (random-walk) biases.

use alloc::vec::Vec;

use nalgebra::Vector3;

use super::trajectory::Trajectory;
use crate::estimate::imu::{GRAVITY, gravity_world};
use crate::event::{ImuSample, TimeDelta, Timestamp};
use crate::rng::SeededRng;

/// Noise model and rate of the simulated IMU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuModel {
    /// Sample rate, Hz (the period is rounded to whole microseconds). Default 200.
    pub rate_hz: f64,
    /// Accelerometer white noise per sample, m/s². Default 0.01 g.
    pub accel_sigma: f64,
    /// Gyro white noise per sample, rad/s. Default 0.1 °/s.
    pub gyro_sigma: f64,
    /// Standard deviation of the initial accelerometer bias, m/s². Default 0.02 (2 mg).
    pub accel_bias_sigma: f64,
    /// Standard deviation of the initial gyro bias, rad/s. Default 0.2 °/s.
    pub gyro_bias_sigma: f64,
    /// Accelerometer-bias random walk, m/s²/√s. Default 10⁻³.
    pub accel_bias_walk: f64,
    /// Gyro-bias random walk, rad/s/√s. Default 10⁻⁴.
    pub gyro_bias_walk: f64,
}

impl Default for ImuModel {
    fn default() -> Self {
        ImuModel {
            rate_hz: 200.0,
            accel_sigma: 0.01 * GRAVITY,
            gyro_sigma: 0.1f64.to_radians(),
            accel_bias_sigma: 0.02,
            gyro_bias_sigma: 0.2f64.to_radians(),
            accel_bias_walk: 1e-3,
            gyro_bias_walk: 1e-4,
        }
    }
}

/// True biases at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biases {
    /// Accelerometer bias, m/s².
    pub accel: Vector3<f64>,
    /// Gyro bias, rad/s.
    pub gyro: Vector3<f64>,
}

fn gauss3(rng: &mut SeededRng) -> Vector3<f64> {
    Vector3::new(rng.normal(), rng.normal(), rng.normal())
}

/// Samples from `start` for `duration`, with the true biases at each sample.
pub fn simulate(
    model: &ImuModel,
    trajectory: &Trajectory,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> (Vec<ImuSample>, Vec<Biases>) {
    let mut rng = SeededRng::new(seed ^ 0x494d_5553);
    let period_us = libm::round(1e6 / model.rate_hz).max(1.0) as i64;
    let period = period_us as f64 * 1e-6;
    let n = (duration.as_micros().max(0) / period_us) as usize + 1;
    let mut ba = gauss3(&mut rng) * model.accel_bias_sigma;
    let mut bg = gauss3(&mut rng) * model.gyro_bias_sigma;
    let g = gravity_world();
    let mut samples = Vec::with_capacity(n);
    let mut biases = Vec::with_capacity(n);
    for k in 0..n {
        let t = start + TimeDelta(k as i64 * period_us);
        let ts = (t - Timestamp(0)).as_secs_f64();
        let rot = trajectory.rotation(ts);
        let f = rot.inverse() * (trajectory.position(ts, 2) - g);
        let accel = f + ba + gauss3(&mut rng) * model.accel_sigma;
        let gyro = trajectory.angular_velocity(ts) + bg + gauss3(&mut rng) * model.gyro_sigma;
        samples.push(ImuSample::new(t, accel, gyro));
        biases.push(Biases {
            accel: ba,
            gyro: bg,
        });
        let s = libm::sqrt(period);
        ba += gauss3(&mut rng) * (model.accel_bias_walk * s);
        bg += gauss3(&mut rng) * (model.gyro_bias_walk * s);
    }
    (samples, biases)
}
