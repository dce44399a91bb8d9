//! The planar SLAM log: controls, range–bearing observations and ground truth per step, as
//! JSON — the format of the shared PythonRobotics logs (`../shared/data/planar_slam/`), which
//! [`PlanarLog::from_json`] reads, and which [`PlanarLog::to_json`] writes for generated
//! scenarios.
//!
//! ## Format
//!
//! Top level: `dt` (s, the control period), `Q_filter` and `R_filter` (the filter's noise as
//! diagonal **variances**: observation `[range², bearing²]`, control `[v², ω²]` or `[v², γ²]`),
//! `steps`; optional: `landmarks` (`[[x, y], …]`, the true map), `Q_sim`/`R_sim` (the
//! simulator's noise, same layout), `max_range`, `seed`, and three keys evstream adds for its
//! own scenarios — `motion_model` (`"unicycle"`, the default, or `"bicycle"`), `wheelbase` (m,
//! required for `"bicycle"`) and `x0` (the initial pose, default `[0, 0, 0]`, known to the
//! filter and part of the ground truth). Unknown keys are ignored.
//!
//! `steps[k]`: `ud` (the noisy control the filter receives), `z` (`[[range, bearing, id], …]`,
//! possibly empty), `x_true` (`[x, y, θ]` after the step); optional `t`, `u` (the true control),
//! `x_dr` (dead reckoning).

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::{self, Write};

use nalgebra::{Matrix2, Vector2, Vector3};

use super::json::{self, Kind, SyntaxError, Value};
use crate::estimate::fastslam::{Algorithm, FastSlamParams, MotionModel, Observation};

/// One step of a log: the control applied, what was observed at its end and the true pose.
#[derive(Clone, Debug, PartialEq)]
pub struct LogStep {
    /// Time at the end of the step, s.
    pub t: f64,
    /// The true control, if recorded.
    pub u: Option<Vector2<f64>>,
    /// The noisy control given to the filter.
    pub ud: Vector2<f64>,
    /// Observations at the end of the step.
    pub z: Vec<Observation>,
    /// The true pose at the end of the step.
    pub x_true: Vector3<f64>,
    /// Dead reckoning from `ud`, if recorded.
    pub x_dr: Option<Vector3<f64>>,
}

/// A whole log; see the [module docs](self).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarLog {
    /// Control period, s.
    pub dt: f64,
    /// Motion model of the robot (and of the filter).
    pub motion: MotionModel,
    /// The initial pose (true, and known to the filter).
    pub initial_pose: Vector3<f64>,
    /// The true landmarks, by id (empty if not recorded).
    pub landmarks: Vec<Vector2<f64>>,
    /// The filter's control-noise covariance (`R_filter`).
    pub control_cov: Matrix2<f64>,
    /// The filter's observation-noise covariance (`Q_filter`).
    pub obs_cov: Matrix2<f64>,
    /// The simulator's control noise (`R_sim`), if recorded.
    pub sim_control_cov: Option<Matrix2<f64>>,
    /// The simulator's observation noise (`Q_sim`), if recorded.
    pub sim_obs_cov: Option<Matrix2<f64>>,
    /// Sensor range, m, if recorded.
    pub max_range: Option<f64>,
    /// The simulator's seed, if recorded.
    pub seed: Option<u64>,
    /// The steps.
    pub steps: Vec<LogStep>,
}

/// Why a log could not be read.
#[derive(Clone, Debug, PartialEq)]
pub enum LogError {
    /// The text is not JSON.
    Syntax(SyntaxError),
    /// A field is missing or has the wrong shape.
    Field {
        /// Where, as a path: `steps[12].z[3]`.
        path: String,
        /// Byte offset of the offending value (of the enclosing object if a key is missing).
        offset: usize,
        /// What was expected.
        expected: &'static str,
    },
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Syntax(e) => e.fmt(f),
            LogError::Field {
                path,
                offset,
                expected,
            } => write!(f, "{path} (byte {offset}): expected {expected}"),
        }
    }
}

impl core::error::Error for LogError {}

impl From<SyntaxError> for LogError {
    fn from(e: SyntaxError) -> Self {
        LogError::Syntax(e)
    }
}

fn field_err(path: &str, v: &Value, expected: &'static str) -> LogError {
    LogError::Field {
        path: path.into(),
        offset: v.offset,
        expected,
    }
}

fn get<'a>(obj: &'a Value, key: &str) -> Option<&'a Value> {
    match &obj.kind {
        Kind::Object(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
        _ => None,
    }
}

fn require<'a>(obj: &'a Value, key: &str, path: &str) -> Result<&'a Value, LogError> {
    get(obj, key).ok_or_else(|| LogError::Field {
        path: join(path, key),
        offset: obj.offset,
        expected: "this key",
    })
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.into()
    } else {
        format!("{path}.{key}")
    }
}

fn number(v: &Value, path: &str) -> Result<f64, LogError> {
    match v.kind {
        Kind::Number(x) => Ok(x),
        _ => Err(field_err(path, v, "a number")),
    }
}

fn numbers<const N: usize>(v: &Value, path: &str) -> Result<[f64; N], LogError> {
    const SHAPES: [&str; 4] = [
        "an array of 0 numbers",
        "an array of 1 number",
        "an array of 2 numbers",
        "an array of 3 numbers",
    ];
    let shape = SHAPES[N.min(3)];
    match &v.kind {
        Kind::Array(items) if items.len() == N => {
            let mut out = [0.0; N];
            for (o, item) in out.iter_mut().zip(items) {
                *o = match item.kind {
                    Kind::Number(x) => x,
                    _ => return Err(field_err(path, item, shape)),
                };
            }
            Ok(out)
        }
        _ => Err(field_err(path, v, shape)),
    }
}

fn array<'a>(v: &'a Value, path: &str) -> Result<&'a [Value], LogError> {
    match &v.kind {
        Kind::Array(items) => Ok(items),
        _ => Err(field_err(path, v, "an array")),
    }
}

fn variances(v: &Value, path: &str) -> Result<Matrix2<f64>, LogError> {
    let [a, b] = numbers::<2>(v, path)?;
    if !(a > 0.0 && b > 0.0) {
        return Err(field_err(path, v, "two positive variances"));
    }
    Ok(Matrix2::new(a, 0.0, 0.0, b))
}

impl PlanarLog {
    /// Reads a log from JSON text.
    pub fn from_json(text: &[u8]) -> Result<PlanarLog, LogError> {
        let root = json::parse(text)?;
        if !matches!(root.kind, Kind::Object(_)) {
            return Err(field_err("(document)", &root, "an object"));
        }
        let dt_v = require(&root, "dt", "")?;
        let dt = number(dt_v, "dt")?;
        if dt <= 0.0 {
            return Err(field_err("dt", dt_v, "a positive number"));
        }
        let motion = match get(&root, "motion_model") {
            None => MotionModel::Unicycle,
            Some(v) => match &v.kind {
                Kind::String(s) if s == "unicycle" => MotionModel::Unicycle,
                Kind::String(s) if s == "bicycle" => {
                    let wv = require(&root, "wheelbase", "")?;
                    let wheelbase = number(wv, "wheelbase")?;
                    if wheelbase <= 0.0 {
                        return Err(field_err("wheelbase", wv, "a positive number"));
                    }
                    MotionModel::Bicycle { wheelbase }
                }
                _ => return Err(field_err("motion_model", v, "\"unicycle\" or \"bicycle\"")),
            },
        };
        let initial_pose = match get(&root, "x0") {
            Some(v) => Vector3::from(numbers::<3>(v, "x0")?),
            None => Vector3::zeros(),
        };
        let mut landmarks = Vec::new();
        if let Some(v) = get(&root, "landmarks") {
            for (i, item) in array(v, "landmarks")?.iter().enumerate() {
                landmarks.push(Vector2::from(numbers::<2>(
                    item,
                    &format!("landmarks[{i}]"),
                )?));
            }
        }
        let obs_cov = variances(require(&root, "Q_filter", "")?, "Q_filter")?;
        let control_cov = variances(require(&root, "R_filter", "")?, "R_filter")?;
        let optional_cov = |key: &str| get(&root, key).map(|v| variances(v, key)).transpose();
        let sim_obs_cov = optional_cov("Q_sim")?;
        let sim_control_cov = optional_cov("R_sim")?;
        let max_range = get(&root, "max_range")
            .map(|v| number(v, "max_range"))
            .transpose()?;
        let seed = match get(&root, "seed") {
            Some(v) => match v.kind {
                Kind::Number(x) if x >= 0.0 && x == libm::floor(x) && x < 1.8e19 => Some(x as u64),
                Kind::Null => None,
                _ => return Err(field_err("seed", v, "a non-negative integer")),
            },
            None => None,
        };
        let steps_v = array(require(&root, "steps", "")?, "steps")?;
        let mut steps = Vec::with_capacity(steps_v.len());
        for (k, s) in steps_v.iter().enumerate() {
            let path = format!("steps[{k}]");
            if !matches!(s.kind, Kind::Object(_)) {
                return Err(field_err(&path, s, "an object"));
            }
            let t = match get(s, "t") {
                Some(v) => number(v, &join(&path, "t"))?,
                None => (k + 1) as f64 * dt,
            };
            let u = get(s, "u")
                .map(|v| numbers::<2>(v, &join(&path, "u")).map(Vector2::from))
                .transpose()?;
            let ud = Vector2::from(numbers::<2>(require(s, "ud", &path)?, &join(&path, "ud"))?);
            let zpath = join(&path, "z");
            let mut z = Vec::new();
            for (j, o) in array(require(s, "z", &path)?, &zpath)?.iter().enumerate() {
                let opath = format!("{zpath}[{j}]");
                let [range, bearing, id] = numbers::<3>(o, &opath)?;
                if !(id >= 0.0 && id == libm::floor(id) && id <= f64::from(u32::MAX)) {
                    return Err(field_err(&opath, o, "a landmark id in 0..2^32"));
                }
                if range < 0.0 {
                    return Err(field_err(&opath, o, "a non-negative range"));
                }
                z.push(Observation {
                    range,
                    bearing,
                    id: id as u32,
                });
            }
            let x_true = Vector3::from(numbers::<3>(
                require(s, "x_true", &path)?,
                &join(&path, "x_true"),
            )?);
            let x_dr = get(s, "x_dr")
                .map(|v| numbers::<3>(v, &join(&path, "x_dr")).map(Vector3::from))
                .transpose()?;
            steps.push(LogStep {
                t,
                u,
                ud,
                z,
                x_true,
                x_dr,
            });
        }
        Ok(PlanarLog {
            dt,
            motion,
            initial_pose,
            landmarks,
            control_cov,
            obs_cov,
            sim_control_cov,
            sim_obs_cov,
            max_range,
            seed,
            steps,
        })
    }

    /// The log as JSON in the format [`from_json`](Self::from_json) reads (numbers printed
    /// with shortest round-trip precision, so reading it back gives the identical log; the
    /// covariances are written as their diagonals).
    pub fn to_json(&self) -> String {
        let mut s = String::new();
        self.write_json(&mut s)
            .expect("writing to a String cannot fail");
        s
    }

    fn write_json(&self, s: &mut String) -> fmt::Result {
        fn num(s: &mut String, v: f64) -> fmt::Result {
            if v.is_finite() {
                write!(s, "{v:?}")
            } else {
                s.write_str("null")
            }
        }
        fn arr(s: &mut String, vs: &[f64]) -> fmt::Result {
            s.push('[');
            for (i, &v) in vs.iter().enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                num(s, v)?;
            }
            s.push(']');
            Ok(())
        }
        let diag = |m: &Matrix2<f64>| [m[(0, 0)], m[(1, 1)]];
        s.push('{');
        if let Some(seed) = self.seed {
            write!(s, "\"seed\": {seed}, ")?;
        }
        s.push_str("\"dt\": ");
        num(s, self.dt)?;
        match self.motion {
            MotionModel::Unicycle => s.push_str(", \"motion_model\": \"unicycle\""),
            MotionModel::Bicycle { wheelbase } => {
                s.push_str(", \"motion_model\": \"bicycle\", \"wheelbase\": ");
                num(s, wheelbase)?;
            }
        }
        s.push_str(", \"x0\": ");
        arr(s, self.initial_pose.as_slice())?;
        if let Some(r) = self.max_range {
            s.push_str(", \"max_range\": ");
            num(s, r)?;
        }
        s.push_str(", \"landmarks\": [");
        for (i, l) in self.landmarks.iter().enumerate() {
            if i > 0 {
                s.push_str(", ");
            }
            arr(s, l.as_slice())?;
        }
        s.push(']');
        for (key, m) in [
            ("Q_sim", self.sim_obs_cov),
            ("R_sim", self.sim_control_cov),
            ("Q_filter", Some(self.obs_cov)),
            ("R_filter", Some(self.control_cov)),
        ] {
            if let Some(m) = m {
                write!(s, ", \"{key}\": ")?;
                arr(s, &diag(&m))?;
            }
        }
        s.push_str(", \"steps\": [");
        for (k, step) in self.steps.iter().enumerate() {
            s.push_str(if k > 0 { ",\n" } else { "\n" });
            s.push_str("{\"t\": ");
            num(s, step.t)?;
            if let Some(u) = step.u {
                s.push_str(", \"u\": ");
                arr(s, u.as_slice())?;
            }
            s.push_str(", \"ud\": ");
            arr(s, step.ud.as_slice())?;
            s.push_str(", \"z\": [");
            for (j, o) in step.z.iter().enumerate() {
                if j > 0 {
                    s.push_str(", ");
                }
                s.push('[');
                num(s, o.range)?;
                s.push_str(", ");
                num(s, o.bearing)?;
                write!(s, ", {}]", o.id)?;
            }
            s.push_str("], \"x_true\": ");
            arr(s, step.x_true.as_slice())?;
            if let Some(x) = step.x_dr {
                s.push_str(", \"x_dr\": ");
                arr(s, x.as_slice())?;
            }
            s.push('}');
        }
        s.push_str("\n]}\n");
        Ok(())
    }

    /// Filter parameters for `algorithm` with `particles`, using the log's motion model and the
    /// noise the log gives the filter (`R_filter`, `Q_filter`).
    pub fn filter_params(&self, algorithm: Algorithm, particles: usize) -> FastSlamParams {
        FastSlamParams::new(
            algorithm,
            particles,
            self.motion,
            self.control_cov,
            self.obs_cov,
        )
    }

    /// The true poses, the initial one first (`steps.len() + 1` of them).
    pub fn truth(&self) -> Vec<Vector3<f64>> {
        core::iter::once(self.initial_pose)
            .chain(self.steps.iter().map(|s| s.x_true))
            .collect()
    }

    /// The dead-reckoning poses, the initial one first, if every step records one.
    pub fn dead_reckoning(&self) -> Option<Vec<Vector3<f64>>> {
        core::iter::once(Some(self.initial_pose))
            .chain(self.steps.iter().map(|s| s.x_dr))
            .collect()
    }

    /// Position RMSE of the dead-reckoning poses against the truth, m, over every state (the
    /// initial one included, as [`Replay::position_rmse`](super::Replay::position_rmse)), if
    /// every step records a dead-reckoning pose.
    pub fn dead_reckoning_rmse(&self) -> Option<f64> {
        let dr: Vec<Vector2<f64>> = self.dead_reckoning()?.iter().map(|p| p.xy()).collect();
        let truth: Vec<Vector2<f64>> = self.truth().iter().map(|p| p.xy()).collect();
        Some(crate::metrics::trajectory::position_rmse(&dr, &truth).unwrap_or(f64::NAN))
    }
}
