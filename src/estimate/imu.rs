//! Strapdown inertial propagation: the navigation state ([`NavState`]: position, velocity,
//! orientation as a unit quaternion, gyro and accelerometer biases) and its integration over an
//! explicit `dt` from one IMU reading ([`NavState::propagate`]). `no_std`.
//!
//! This is the dead-reckoning model 𝓕 of paper 000 §3.2 ("orientation integration + velocity
//! propagation"). Conventions:
//!
//! - the world frame has `z` up; gravity is `g_w = (0, 0, −g)` with `g` = [`GRAVITY`];
//! - the body frame is the frame the IMU reports in (here: the camera frame, IMU and camera
//!   co-located); `q` rotates body vectors into the world (`v_w = q · v_b`), as [`Pose`] does;
//! - the accelerometer measures specific force `f_b = Rᵀ (a_w − g_w) + b_a + n_a` (it reads
//!   `+g` upwards at rest), the gyro `ω_b + b_g + n_g`.
//!
//! One step over `dt` with bias-corrected readings `ω = ω_m − b_g`, `f = f_m − b_a`:
//!
//! ```text
//! q⁺ = q ⊗ Exp(ω dt)                           (exact on SO(3) for constant ω)
//! a_w = R(q ⊗ Exp(ω dt / 2)) f + g_w           (mid-interval attitude)
//! p⁺ = p + v dt + ½ a_w dt²,   v⁺ = v + a_w dt
//! ```
//!
//! Biases are constant over a step (their random walk is the filters' process noise).

use nalgebra::{UnitQuaternion, Vector3};

use crate::event::Pose;
use crate::event::Timestamp;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.80665;

/// Gravity in the world frame (`z` up).
#[inline]
pub fn gravity_world() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -GRAVITY)
}

/// The state every estimator carries: pose, velocity and IMU biases.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavState {
    /// Body origin in the world frame, m.
    pub p: Vector3<f64>,
    /// Body velocity in the world frame, m/s.
    pub v: Vector3<f64>,
    /// Rotation body → world.
    pub q: UnitQuaternion<f64>,
    /// Gyro bias, rad/s.
    pub bg: Vector3<f64>,
    /// Accelerometer bias, m/s².
    pub ba: Vector3<f64>,
}

impl Default for NavState {
    fn default() -> Self {
        NavState {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
        }
    }
}

impl NavState {
    /// A state at `pose` moving with `velocity`, biases zero.
    pub fn from_pose(pose: &Pose, velocity: Vector3<f64>) -> Self {
        NavState {
            p: pose.position,
            v: velocity,
            q: pose.orientation,
            ..NavState::default()
        }
    }

    /// The pose part, stamped `t`.
    pub fn pose(&self, t: Timestamp) -> Pose {
        Pose::new(t, self.p, self.q)
    }

    /// Integrates one IMU reading (specific force `accel`, m/s²; angular rate `gyro`, rad/s, both
    /// in the body frame, biases not removed) over `dt` seconds with gravity `g_w`. A `dt ≤ 0` or
    /// non-finite `dt` leaves the state unchanged.
    #[inline]
    pub fn propagate(
        &mut self,
        accel: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt: f64,
        g_w: &Vector3<f64>,
    ) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let w = gyro - self.bg;
        let f = accel - self.ba;
        let half = UnitQuaternion::from_scaled_axis(w * (0.5 * dt));
        let mid = self.q * half;
        let a_w = mid * f + g_w;
        self.p += self.v * dt + a_w * (0.5 * dt * dt);
        self.v += a_w * dt;
        self.q = mid * half;
    }
}

/// Roll and pitch from one accelerometer reading at rest (the specific force points up in the
/// world), yaw zero: the usual static initial alignment. `None` for a reading too small to
/// define "up".
pub fn level_from_accel(accel: &Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let n = accel.norm();
    if !(n > 1e-3 && n.is_finite()) {
        return None;
    }
    // The rotation taking the measured "up" (body frame) onto world z.
    UnitQuaternion::rotation_between(&(accel / n), &Vector3::z()).or_else(|| {
        // Antiparallel: upside down; turn half a revolution about body x.
        Some(UnitQuaternion::from_axis_angle(
            &Vector3::x_axis(),
            core::f64::consts::PI,
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    #[test]
    fn at_rest_with_the_reaction_to_gravity_nothing_moves() {
        let mut s = NavState::default();
        let g = gravity_world();
        for _ in 0..2000 {
            s.propagate(&Vector3::new(0.0, 0.0, GRAVITY), &Vector3::zeros(), DT, &g);
        }
        assert!(s.p.norm() < 1e-9 && s.v.norm() < 1e-9, "{:?}", s);
    }

    #[test]
    fn constant_rate_integrates_exactly_on_so3() {
        let mut s = NavState::default();
        let w = Vector3::new(0.3, -0.2, 0.9);
        for _ in 0..1000 {
            s.propagate(&Vector3::zeros(), &w, DT, &Vector3::zeros());
        }
        let expected = UnitQuaternion::from_scaled_axis(w * 5.0);
        assert!(s.q.angle_to(&expected) < 1e-9);
    }

    #[test]
    fn constant_world_acceleration_gives_the_parabola() {
        // Body rotated 90° about z; specific force along body −y is world +x acceleration.
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), core::f64::consts::FRAC_PI_2);
        let mut s = NavState {
            q,
            v: Vector3::new(0.0, 1.0, 0.0),
            ..NavState::default()
        };
        let g = gravity_world();
        let a_w = Vector3::new(2.0, 0.0, 0.0);
        let f_b = q.inverse() * (a_w - g);
        for _ in 0..400 {
            s.propagate(&f_b, &Vector3::zeros(), DT, &g);
        }
        let t = 2.0;
        let p = Vector3::new(0.5 * 2.0 * t * t, t, 0.0);
        assert!((s.p - p).norm() < 1e-9, "{}", s.p);
        assert!((s.v - Vector3::new(4.0, 1.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn biases_are_removed_before_integration() {
        let bg = Vector3::new(0.01, 0.02, -0.03);
        let ba = Vector3::new(0.1, -0.2, 0.05);
        let mut s = NavState {
            bg,
            ba,
            ..NavState::default()
        };
        let g = gravity_world();
        for _ in 0..200 {
            s.propagate(&(Vector3::new(0.0, 0.0, GRAVITY) + ba), &bg, DT, &g);
        }
        assert!(s.p.norm() < 1e-9 && s.q.angle() < 1e-12);
    }

    #[test]
    fn rotating_while_accelerating_matches_a_fine_integration() {
        // Coarse steps against 100× finer steps: the mid-interval attitude keeps the error
        // second order.
        let w = Vector3::new(0.0, 0.0, 1.5);
        let f = Vector3::new(1.0, 0.0, GRAVITY);
        let g = gravity_world();
        let run = |dt: f64, n: usize| {
            let mut s = NavState::default();
            for _ in 0..n {
                s.propagate(&f, &w, dt, &g);
            }
            s
        };
        let coarse = run(0.01, 100);
        let fine = run(0.0001, 10_000);
        assert!((coarse.p - fine.p).norm() < 1e-4, "{}", coarse.p - fine.p);
    }

    #[test]
    fn bad_dt_is_ignored_and_level_alignment_finds_up() {
        let mut s = NavState::default();
        s.propagate(&Vector3::x(), &Vector3::x(), f64::NAN, &gravity_world());
        s.propagate(&Vector3::x(), &Vector3::x(), -1.0, &gravity_world());
        assert_eq!(s, NavState::default());
        let tilt = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.0);
        let f_b = tilt.inverse() * Vector3::new(0.0, 0.0, GRAVITY);
        let q = level_from_accel(&f_b).unwrap();
        assert!(((q * f_b) - Vector3::new(0.0, 0.0, GRAVITY)).norm() < 1e-9);
        assert!(level_from_accel(&Vector3::zeros()).is_none());
    }
}
