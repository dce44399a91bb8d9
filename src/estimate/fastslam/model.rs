//! The planar robot's motion models and the range–bearing observation model, with the
//! Jacobians the filters linearise with.
//!
//! A pose is `[x, y, θ]` (metres, metres, radians, θ wrapped to `[-π, π)`); a control is a
//! 2-vector whose meaning depends on the [`MotionModel`]; a landmark is a point `[x, y]`.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

/// `a` wrapped to `[-π, π)`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    if (-PI..PI).contains(&a) {
        return a;
    }
    let w = a - TAU * libm::floor((a + PI) / TAU);
    // Round-off can land exactly on π.
    if w >= PI { w - TAU } else { w }
}

/// How a control moves the robot over one step of `dt` seconds (Euler integration, the
/// heading of the start of the step — as in the simulators the logs come from).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotionModel {
    /// Control `[v, ω]` (m/s, rad/s): `x += v·dt·cos θ`, `y += v·dt·sin θ`, `θ += ω·dt`. The
    /// model of the PythonRobotics FastSLAM examples and of the shared planar logs.
    Unicycle,
    /// Control `[v, γ]` (m/s, steering angle in rad), a car-like robot with the given wheelbase
    /// (m): `x += v·dt·cos(θ+γ)`, `y += v·dt·sin(θ+γ)`, `θ += v·dt·sin γ / wheelbase`. The model
    /// of T. Bailey's FastSLAM simulator, which paper 003's settings (0.8 m wheelbase, steering
    /// noise σ_γ) follow.
    Bicycle {
        /// Distance between the axles, metres (> 0).
        wheelbase: f64,
    },
}

impl MotionModel {
    /// The pose after applying `u` for `dt` seconds.
    #[inline]
    pub fn predict(&self, pose: &Vector3<f64>, u: &Vector2<f64>, dt: f64) -> Vector3<f64> {
        let (x, y, th) = (pose[0], pose[1], pose[2]);
        match *self {
            MotionModel::Unicycle => {
                let (s, c) = libm::sincos(th);
                Vector3::new(
                    x + u[0] * dt * c,
                    y + u[0] * dt * s,
                    wrap_angle(th + u[1] * dt),
                )
            }
            MotionModel::Bicycle { wheelbase } => {
                let (s, c) = libm::sincos(th + u[1]);
                Vector3::new(
                    x + u[0] * dt * c,
                    y + u[0] * dt * s,
                    wrap_angle(th + u[0] * dt * libm::sin(u[1]) / wheelbase),
                )
            }
        }
    }

    /// Jacobians of [`predict`](Self::predict) with respect to the pose (`F_x`, 3×3) and to the
    /// control (`F_u`, 3×2), at `(pose, u)`.
    #[inline]
    pub fn jacobians(
        &self,
        pose: &Vector3<f64>,
        u: &Vector2<f64>,
        dt: f64,
    ) -> (Matrix3<f64>, Matrix3x2<f64>) {
        match *self {
            MotionModel::Unicycle => {
                let (s, c) = libm::sincos(pose[2]);
                let vdt = u[0] * dt;
                (
                    Matrix3::new(1.0, 0.0, -vdt * s, 0.0, 1.0, vdt * c, 0.0, 0.0, 1.0),
                    Matrix3x2::new(dt * c, 0.0, dt * s, 0.0, 0.0, dt),
                )
            }
            MotionModel::Bicycle { wheelbase } => {
                let (s, c) = libm::sincos(pose[2] + u[1]);
                let (sg, cg) = libm::sincos(u[1]);
                let vdt = u[0] * dt;
                (
                    Matrix3::new(1.0, 0.0, -vdt * s, 0.0, 1.0, vdt * c, 0.0, 0.0, 1.0),
                    Matrix3x2::new(
                        dt * c,
                        -vdt * s,
                        dt * s,
                        vdt * c,
                        dt * sg / wheelbase,
                        vdt * cg / wheelbase,
                    ),
                )
            }
        }
    }

    /// `Err` with the reason when the model's constants are unusable.
    pub(crate) fn check(&self) -> Result<(), &'static str> {
        match *self {
            MotionModel::Unicycle => Ok(()),
            MotionModel::Bicycle { wheelbase } if wheelbase > 0.0 && wheelbase.is_finite() => {
                Ok(())
            }
            MotionModel::Bicycle { .. } => Err("wheelbase must be > 0 and finite"),
        }
    }
}

/// One range–bearing measurement of a landmark with known identity (known data association,
/// as in all of paper 003's experiments).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Distance to the landmark, metres.
    pub range: f64,
    /// Direction of the landmark relative to the robot's heading, radians.
    pub bearing: f64,
    /// The landmark's identity.
    pub id: u32,
}

impl Observation {
    /// `[range, bearing]`.
    #[inline]
    pub fn z(&self) -> Vector2<f64> {
        Vector2::new(self.range, self.bearing)
    }
}

/// The range–bearing model `h(s, m)` linearised at a pose and a landmark: the predicted
/// measurement and its Jacobians with respect to the landmark (`G_m`, paper 003's `G_θ`) and to
/// the pose (`G_s`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Predicted {
    /// `[range, bearing]` expected from the pose.
    pub z: Vector2<f64>,
    /// `∂h/∂m`, 2×2.
    pub g_m: Matrix2<f64>,
    /// `∂h/∂s`, 2×3.
    pub g_s: Matrix2x3<f64>,
}

/// Predicts the measurement of `landmark` from `pose`; `None` when the landmark sits on the
/// robot (range below 1 µm: the bearing and the Jacobians are undefined).
#[inline]
pub fn predict_observation(pose: &Vector3<f64>, landmark: &Vector2<f64>) -> Option<Predicted> {
    let dx = landmark[0] - pose[0];
    let dy = landmark[1] - pose[1];
    let q = dx * dx + dy * dy;
    if q.is_nan() || q <= 1e-12 {
        return None;
    }
    let r = libm::sqrt(q);
    Some(Predicted {
        z: Vector2::new(r, wrap_angle(libm::atan2(dy, dx) - pose[2])),
        g_m: Matrix2::new(dx / r, dy / r, -dy / q, dx / q),
        g_s: Matrix2x3::new(-dx / r, -dy / r, 0.0, dy / q, -dx / q, -1.0),
    })
}

/// `z − ẑ` with the bearing difference wrapped.
#[inline]
pub fn innovation(z: &Vector2<f64>, predicted: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(z[0] - predicted[0], wrap_angle(z[1] - predicted[1]))
}

/// The landmark position an observation implies from `pose` (the inverse of `h`).
#[inline]
pub fn landmark_from_observation(pose: &Vector3<f64>, obs: &Observation) -> Vector2<f64> {
    let (s, c) = libm::sincos(pose[2] + obs.bearing);
    Vector2::new(pose[0] + obs.range * c, pose[1] + obs.range * s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 7.0, 1e6, -1e6] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!(libm::fabs(libm::sin(w) - libm::sin(a)) < 1e-9);
            assert!(libm::fabs(libm::cos(w) - libm::cos(a)) < 1e-9);
        }
        assert_eq!(wrap_angle(PI), -PI);
    }

    fn numeric_jacobian<const R: usize>(
        f: impl Fn(&[f64]) -> [f64; R],
        at: &[f64],
    ) -> alloc::vec::Vec<[f64; R]> {
        let h = 1e-6;
        (0..at.len())
            .map(|j| {
                let mut p = at.to_vec();
                let mut m = at.to_vec();
                p[j] += h;
                m[j] -= h;
                let (fp, fm) = (f(&p), f(&m));
                core::array::from_fn(|i| (fp[i] - fm[i]) / (2.0 * h))
            })
            .collect()
    }

    #[test]
    fn motion_jacobians_match_finite_differences() {
        let dt = 0.1;
        for model in [
            MotionModel::Unicycle,
            MotionModel::Bicycle { wheelbase: 0.8 },
        ] {
            let pose = Vector3::new(1.0, -2.0, 0.7);
            let u = Vector2::new(0.5, 0.2);
            let (fx, fu) = model.jacobians(&pose, &u, dt);
            let f = |s: &[f64]| {
                let p = model.predict(&Vector3::new(s[0], s[1], s[2]), &u, dt);
                [p[0], p[1], p[2]]
            };
            for (j, col) in numeric_jacobian(f, pose.as_slice()).iter().enumerate() {
                for i in 0..3 {
                    assert!((fx[(i, j)] - col[i]).abs() < 1e-7, "{model:?} Fx {i}{j}");
                }
            }
            let g = |c: &[f64]| {
                let p = model.predict(&pose, &Vector2::new(c[0], c[1]), dt);
                [p[0], p[1], p[2]]
            };
            for (j, col) in numeric_jacobian(g, u.as_slice()).iter().enumerate() {
                for i in 0..3 {
                    assert!((fu[(i, j)] - col[i]).abs() < 1e-7, "{model:?} Fu {i}{j}");
                }
            }
        }
    }

    #[test]
    fn observation_jacobians_match_finite_differences_and_inverse() {
        let pose = Vector3::new(1.0, 2.0, -0.4);
        let lm = Vector2::new(4.0, -1.5);
        let p = predict_observation(&pose, &lm).unwrap();
        let h = |s: &[f64], m: &[f64]| {
            let z = predict_observation(&Vector3::new(s[0], s[1], s[2]), &Vector2::new(m[0], m[1]))
                .unwrap()
                .z;
            [z[0], z[1]]
        };
        for (j, col) in numeric_jacobian(|m| h(pose.as_slice(), m), lm.as_slice())
            .iter()
            .enumerate()
        {
            for (i, c) in col.iter().enumerate() {
                assert!((p.g_m[(i, j)] - c).abs() < 1e-7);
            }
        }
        for (j, col) in numeric_jacobian(|s| h(s, lm.as_slice()), pose.as_slice())
            .iter()
            .enumerate()
        {
            for (i, c) in col.iter().enumerate() {
                assert!((p.g_s[(i, j)] - c).abs() < 1e-7);
            }
        }
        let obs = Observation {
            range: p.z[0],
            bearing: p.z[1],
            id: 0,
        };
        assert!((landmark_from_observation(&pose, &obs) - lm).norm() < 1e-12);
        assert!(predict_observation(&pose, &Vector2::new(1.0, 2.0)).is_none());
        let d = innovation(
            &Vector2::new(1.0, PI - 0.01),
            &Vector2::new(1.0, -PI + 0.01),
        );
        assert!((d[1] + 0.02).abs() < 1e-12);
    }
}
