//! Smooth drone flights through the warehouse: a seeded closed loop around the room's centre
//! with height and lateral oscillations, the camera looking ahead and somewhat outwards, small
//! roll and pitch. Position, velocity and acceleration are analytic (sums of sinusoids);
//! angular velocity is the central difference of the attitude on SO(3) (error ~10⁻¹⁰ rad/s).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::rng::SeededRng;

/// One sinusoidal term `a · sin(ω t + φ)` on each axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Wave {
    amp: Vector3<f64>,
    omega: f64,
    phase: f64,
}

impl Wave {
    fn eval(&self, t: f64, order: u32) -> Vector3<f64> {
        let x = self.omega * t + self.phase;
        let w = self.omega;
        let (s, c) = (libm::sin(x), libm::cos(x));
        match order {
            0 => self.amp * s,
            1 => self.amp * (c * w),
            _ => self.amp * (-s * w * w),
        }
    }
}

/// A flight: position, attitude and their derivatives as functions of time (seconds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trajectory {
    center: Vector3<f64>,
    radii: (f64, f64),
    omega: f64,
    phase: f64,
    waves: [Wave; 3],
    yaw_offset: f64,
    yaw_wave: (f64, f64, f64),
    roll_wave: (f64, f64, f64),
    pitch_wave: (f64, f64, f64),
}

/// Rotation from the camera frame (x right, y down, z forward) to the drone body frame
/// (x forward, y left, z up).
pub fn body_from_camera() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
}

impl Trajectory {
    /// The flight of `seed`: loop radii 2–3 m, about 0.8–1.3 m/s, height 1.2–2 m ± 0.1–0.35 m.
    pub fn generate(seed: u64) -> Self {
        let mut rng = SeededRng::new(seed ^ 0x464c_4947_4854);
        let rx = 2.0 + rng.unit();
        let ry = 2.0 + rng.unit();
        let speed = 0.8 + 0.5 * rng.unit();
        let dir = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let omega = dir * speed / (0.5 * (rx + ry));
        let wave = |rng: &mut SeededRng, lat: f64, vert: f64, w: (f64, f64)| Wave {
            amp: Vector3::new(
                (rng.unit() - 0.5) * 2.0 * lat,
                (rng.unit() - 0.5) * 2.0 * lat,
                (rng.unit() - 0.5) * 2.0 * vert,
            ),
            omega: w.0 + (w.1 - w.0) * rng.unit(),
            phase: rng.unit() * core::f64::consts::TAU,
        };
        let waves = [
            wave(&mut rng, 0.0, 0.35, (0.5, 1.0)),
            wave(&mut rng, 0.2, 0.05, (0.7, 1.3)),
            wave(&mut rng, 0.1, 0.05, (1.3, 2.0)),
        ];
        let ang = |rng: &mut SeededRng, amp: f64| {
            (
                amp * (0.5 + 0.5 * rng.unit()),
                0.6 + 1.2 * rng.unit(),
                rng.unit() * core::f64::consts::TAU,
            )
        };
        Trajectory {
            center: Vector3::new(5.0, 5.0, 1.2 + 0.8 * rng.unit()),
            radii: (rx, ry),
            omega,
            phase: rng.unit() * core::f64::consts::TAU,
            waves,
            // Look outwards of the tangent by 0.3–0.7 rad, towards the walls.
            yaw_offset: -dir * (0.3 + 0.4 * rng.unit()),
            yaw_wave: ang(&mut rng, 0.25),
            roll_wave: ang(&mut rng, 0.08),
            pitch_wave: ang(&mut rng, 0.08),
        }
    }

    /// Position (order 0), velocity (1) or acceleration (2) at `t`, world, SI units.
    pub fn position(&self, t: f64, order: u32) -> Vector3<f64> {
        let x = self.omega * t + self.phase;
        let w = self.omega;
        let (s, c) = (libm::sin(x), libm::cos(x));
        let (rx, ry) = self.radii;
        let base = match order {
            0 => self.center + Vector3::new(rx * c, ry * s, 0.0),
            1 => Vector3::new(-rx * s * w, ry * c * w, 0.0),
            _ => Vector3::new(-rx * c * w * w, -ry * s * w * w, 0.0),
        };
        self.waves
            .iter()
            .fold(base, |acc, wave| acc + wave.eval(t, order))
    }

    fn angle(w: (f64, f64, f64), t: f64) -> f64 {
        w.0 * libm::sin(w.1 * t + w.2)
    }

    /// Camera → world rotation at `t`.
    pub fn rotation(&self, t: f64) -> Rotation3<f64> {
        let v = self.position(t, 1);
        let heading = libm::atan2(v.y, v.x);
        let yaw = heading + self.yaw_offset + Self::angle(self.yaw_wave, t);
        let body = Rotation3::from_euler_angles(
            Self::angle(self.roll_wave, t),
            Self::angle(self.pitch_wave, t),
            yaw,
        );
        body * Rotation3::from_matrix_unchecked(body_from_camera())
    }

    /// Camera → world orientation at `t`.
    pub fn orientation(&self, t: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.rotation(t))
    }

    /// Angular velocity in the camera frame at `t`, rad/s.
    pub fn angular_velocity(&self, t: f64) -> Vector3<f64> {
        let h = 1e-5;
        let d = self.rotation(t - h).inverse() * self.rotation(t + h);
        d.scaled_axis() / (2.0 * h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_agree_with_finite_differences_and_the_flight_stays_inside() {
        let tr = Trajectory::generate(4);
        for k in 0..50 {
            let t = k as f64 * 0.6;
            let h = 1e-4;
            let v = (tr.position(t + h, 0) - tr.position(t - h, 0)) / (2.0 * h);
            assert!((v - tr.position(t, 1)).norm() < 1e-6);
            let a = (tr.position(t + h, 1) - tr.position(t - h, 1)) / (2.0 * h);
            assert!((a - tr.position(t, 2)).norm() < 1e-6);
            let p = tr.position(t, 0);
            assert!(p.x > 1.5 && p.x < 8.5 && p.y > 1.5 && p.y < 8.5 && p.z > 0.5 && p.z < 2.6);
            // The angular velocity integrates the attitude.
            let dt = 1e-3;
            let pred = tr.rotation(t) * Rotation3::new(tr.angular_velocity(t + dt / 2.0) * dt);
            let e = nalgebra::UnitQuaternion::from_rotation_matrix(
                &(pred.inverse() * tr.rotation(t + dt)),
            )
            .angle();
            assert!(e < 1e-8, "{e}");
        }
        let v = tr.position(3.0, 1).norm();
        assert!(v > 0.5 && v < 2.0, "{v}");
    }
}
