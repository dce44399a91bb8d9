//! Generated planar SLAM scenarios with ground truth: a car-like robot driving a rectangular
//! loop of waypoints through a field of point landmarks, a range–bearing sensor with a
//! limited range and field of view — the simulation of paper 003's §5 (after T. Bailey's
//! FastSLAM simulator, whose vehicle and controller it uses).
//!
//! Paper 003 gives: 0.8 m wheelbase, `v = 0.5 m/s`, `30 °/s` (read here as the steering rate
//! limit, the role the paper's "angular velocity" plays in Bailey's controller), control noise
//! `σ_v = 0.05 m/s`, `σ_γ = 2°`, range–bearing noise `σ_r = 0.08 m`, `σ_θ = 4°`, a 180° frontal
//! field of view, 60 landmarks in 50 × 50 m and 100 × 100 m worlds (Tables 1–2), 30 × 60 m and
//! 100 × 100 m worlds with 300 m and 500 m of travel (Table 3), and for the consistency test
//! (Fig. 3) `σ_v = 0.1 m/s`, `σ_γ = 3°`, `σ_r = 0.05 m`, `σ_θ = 1°` with control at 50 Hz and
//! observations at 10 Hz. What it does not give is filled in and marked below: the sensor range
//! (30 m, Bailey's default), the maximum steering angle (30°, Bailey's), the path (a
//! rectangular loop inset from the world's border), the length of the Tables 1–2 runs (one lap)
//! and the landmark layout (uniform at random, per seed). The same 50 Hz / 10 Hz rates are used
//! for every scenario. The true robot is driven by the commanded controls; the filter receives
//! them with noise added (`ud`), as in Bailey's and the PythonRobotics simulators.

use alloc::vec::Vec;
use core::f64::consts::PI;

use nalgebra::{Matrix2, Vector2, Vector3};

use super::log::{LogStep, PlanarLog};
use crate::estimate::fastslam::model::{MotionModel, Observation, predict_observation, wrap_angle};
use crate::params::ParamError;
use crate::rng::SeededRng;

const DEG: f64 = PI / 180.0;

/// A scenario's parameters; the constructors give paper 003's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scenario {
    /// World width (x), m; the world is `[0, width] × [0, height]`.
    pub width: f64,
    /// World height (y), m.
    pub height: f64,
    /// Landmarks, placed uniformly at random over the world.
    pub landmarks: usize,
    /// Distance of the rectangular waypoint loop from the world's border, m.
    pub inset: f64,
    /// Distance to drive, m (the run ends when it is reached).
    pub path_length: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Wheelbase, m.
    pub wheelbase: f64,
    /// Largest steering angle, rad.
    pub max_steer: f64,
    /// Largest steering rate, rad/s.
    pub max_steer_rate: f64,
    /// A waypoint counts as reached within this distance, m.
    pub waypoint_radius: f64,
    /// Speed noise (standard deviation), m/s.
    pub sigma_v: f64,
    /// Steering noise (standard deviation), rad.
    pub sigma_steer: f64,
    /// Range noise (standard deviation), m.
    pub sigma_range: f64,
    /// Bearing noise (standard deviation), rad.
    pub sigma_bearing: f64,
    /// Sensor range, m.
    pub max_range: f64,
    /// Full field of view, rad, centred on the heading.
    pub field_of_view: f64,
    /// Control period, s.
    pub dt: f64,
    /// Observations every this many control steps.
    pub observe_every: usize,
}

impl Scenario {
    /// Paper 003 Table 1: 50 × 50 m, 60 landmarks; one lap of a loop 10 m inside the border
    /// (120 m).
    pub fn paper_50x50() -> Scenario {
        Scenario {
            width: 50.0,
            height: 50.0,
            landmarks: 60,
            inset: 10.0,
            path_length: 120.0,
            speed: 0.5,
            wheelbase: 0.8,
            max_steer: 30.0 * DEG,
            max_steer_rate: 30.0 * DEG,
            waypoint_radius: 1.0,
            sigma_v: 0.05,
            sigma_steer: 2.0 * DEG,
            sigma_range: 0.08,
            sigma_bearing: 4.0 * DEG,
            max_range: 30.0,
            field_of_view: PI,
            dt: 0.02,
            observe_every: 5,
        }
    }

    /// Paper 003 Table 2: 100 × 100 m, 60 landmarks; one lap of a loop 15 m inside the border
    /// (280 m).
    pub fn paper_100x100() -> Scenario {
        Scenario {
            width: 100.0,
            height: 100.0,
            inset: 15.0,
            path_length: 280.0,
            ..Scenario::paper_50x50()
        }
    }

    /// Paper 003 Table 3, first row: 30 × 60 m, 300 m of travel (a 20 × 50 m loop, about two
    /// laps), 60 landmarks (the paper does not say how many).
    pub fn table3_30x60() -> Scenario {
        Scenario {
            width: 30.0,
            height: 60.0,
            inset: 5.0,
            path_length: 300.0,
            ..Scenario::paper_50x50()
        }
    }

    /// Paper 003 Table 3, second row: 100 × 100 m, 500 m of travel.
    pub fn table3_100x100() -> Scenario {
        Scenario {
            path_length: 500.0,
            ..Scenario::paper_100x100()
        }
    }

    /// Paper 003 Fig. 3: a scenario with the consistency test's noise (`σ_v = 0.1 m/s`,
    /// `σ_γ = 3°`, `σ_r = 0.05 m`, `σ_θ = 1°`).
    pub fn with_consistency_noise(self) -> Scenario {
        Scenario {
            sigma_v: 0.1,
            sigma_steer: 3.0 * DEG,
            sigma_range: 0.05,
            sigma_bearing: 1.0 * DEG,
            ..self
        }
    }

    /// The parameters' problems, if any.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("width", self.width),
            ("height", self.height),
            ("speed", self.speed),
            ("wheelbase", self.wheelbase),
            ("max_steer", self.max_steer),
            ("max_steer_rate", self.max_steer_rate),
            ("waypoint_radius", self.waypoint_radius),
            ("sigma_v", self.sigma_v),
            ("sigma_steer", self.sigma_steer),
            ("sigma_range", self.sigma_range),
            ("sigma_bearing", self.sigma_bearing),
            ("max_range", self.max_range),
            ("field_of_view", self.field_of_view),
            ("dt", self.dt),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new(
                    "planar_scenario",
                    name,
                    v,
                    "> 0 and finite",
                ));
            }
        }
        if !(self.path_length >= 0.0 && self.path_length.is_finite()) {
            let v = self.path_length;
            return Err(ParamError::new("planar_scenario", "path_length", v, ">= 0"));
        }
        if !(self.inset >= 0.0 && 2.0 * self.inset < self.width.min(self.height)) {
            let v = self.inset;
            return Err(ParamError::new(
                "planar_scenario",
                "inset",
                v,
                "< half the world",
            ));
        }
        if self.observe_every == 0 {
            return Err(ParamError::new(
                "planar_scenario",
                "observe_every",
                0,
                ">= 1",
            ));
        }
        if self.path_length / (self.speed * self.dt) > 1e8 {
            let v = self.path_length;
            return Err(ParamError::new(
                "planar_scenario",
                "path_length",
                v,
                "<= 1e8 steps",
            ));
        }
        Ok(())
    }

    /// The waypoint loop, counter-clockwise from the lower-left corner.
    pub fn waypoints(&self) -> [Vector2<f64>; 4] {
        let (a, w, h) = (self.inset, self.width, self.height);
        [
            Vector2::new(a, a),
            Vector2::new(w - a, a),
            Vector2::new(w - a, h - a),
            Vector2::new(a, h - a),
        ]
    }

    /// Landmarks placed uniformly at random over the world, from `seed`.
    pub fn random_landmarks(&self, seed: u64) -> Vec<Vector2<f64>> {
        let mut rng = SeededRng::new(seed);
        (0..self.landmarks)
            .map(|_| Vector2::new(rng.unit() * self.width, rng.unit() * self.height))
            .collect()
    }

    /// Drives the scenario with landmarks and noise drawn from `seed`.
    pub fn generate(&self, seed: u64) -> Result<PlanarLog, ParamError> {
        self.generate_with(self.random_landmarks(seed), seed)
    }

    /// Drives the scenario through the given landmarks (ids are their indices), with control
    /// and measurement noise drawn from `noise_seed`: Monte-Carlo runs over one map.
    pub fn generate_with(
        &self,
        landmarks: Vec<Vector2<f64>>,
        noise_seed: u64,
    ) -> Result<PlanarLog, ParamError> {
        self.validate()?;
        // A stream apart from the layout's, so that one seed can serve for both.
        let mut rng = SeededRng::new(noise_seed ^ 0x6e6f_6973_655f_7365);
        let model = MotionModel::Bicycle {
            wheelbase: self.wheelbase,
        };
        let wp = self.waypoints();
        let start = Vector3::new(wp[0][0], wp[0][1], 0.0);
        let (mut x, mut dr) = (start, start);
        let (mut target, mut steer) = (1usize, 0.0f64);
        // Steps of speed·dt until path_length is covered (the tolerance absorbs the round-off
        // of path_length / (speed·dt) for lengths that are whole multiples).
        let n_steps =
            libm::ceil(self.path_length / (self.speed * self.dt) - 1e-9).max(0.0) as usize;
        let mut steps = Vec::with_capacity(n_steps);
        for k in 1..=n_steps {
            // Bailey's compute_steering: turn towards the current waypoint at a bounded rate.
            if (wp[target] - x.xy()).norm_squared() < self.waypoint_radius * self.waypoint_radius {
                target = (target + 1) % wp.len();
            }
            let d = wp[target] - x.xy();
            let want = wrap_angle(libm::atan2(d[1], d[0]) - x[2] - steer);
            let max_delta = self.max_steer_rate * self.dt;
            steer =
                (steer + want.clamp(-max_delta, max_delta)).clamp(-self.max_steer, self.max_steer);
            let u = Vector2::new(self.speed, steer);
            x = model.predict(&x, &u, self.dt);
            let ud = Vector2::new(
                u[0] + self.sigma_v * rng.normal(),
                u[1] + self.sigma_steer * rng.normal(),
            );
            dr = model.predict(&dr, &ud, self.dt);
            let mut z = Vec::new();
            if k % self.observe_every == 0 {
                for (id, m) in landmarks.iter().enumerate() {
                    let Some(p) = predict_observation(&x, m) else {
                        continue;
                    };
                    if p.z[0] <= self.max_range && libm::fabs(p.z[1]) <= 0.5 * self.field_of_view {
                        z.push(Observation {
                            range: (p.z[0] + self.sigma_range * rng.normal()).max(0.0),
                            bearing: wrap_angle(p.z[1] + self.sigma_bearing * rng.normal()),
                            id: id as u32,
                        });
                    }
                }
            }
            steps.push(LogStep {
                t: k as f64 * self.dt,
                u: Some(u),
                ud,
                z,
                x_true: x,
                x_dr: Some(dr),
            });
        }
        let control_cov = Matrix2::new(
            self.sigma_v * self.sigma_v,
            0.0,
            0.0,
            self.sigma_steer * self.sigma_steer,
        );
        let obs_cov = Matrix2::new(
            self.sigma_range * self.sigma_range,
            0.0,
            0.0,
            self.sigma_bearing * self.sigma_bearing,
        );
        Ok(PlanarLog {
            dt: self.dt,
            motion: model,
            initial_pose: start,
            landmarks,
            control_cov,
            obs_cov,
            sim_control_cov: Some(control_cov),
            sim_obs_cov: Some(obs_cov),
            max_range: Some(self.max_range),
            seed: Some(noise_seed),
            steps,
        })
    }
}
