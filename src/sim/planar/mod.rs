//! Planar landmark SLAM data: a robot with a range–bearing sensor, as logs that FastSLAM
//! replays ([`replay`]) and judges against ground truth. Logs come from the shared
//! PythonRobotics files ([`PlanarLog::from_json`]) or from [`Scenario`]s that generate paper
//! 003's settings. `no_std` (the JSON reader and writer are this module's own).
//!
//! ```
//! use evstream::estimate::fastslam::Algorithm;
//! use evstream::sim::planar::{Scenario, replay};
//!
//! let scenario = Scenario { path_length: 10.0, ..Scenario::paper_50x50() };
//! let log = scenario.generate(1).unwrap();
//! let run = replay(&log, log.filter_params(Algorithm::FastSlam2, 10), 1).unwrap();
//! assert_eq!(run.estimates.len(), log.steps.len() + 1);
//! assert!(run.position_rmse(&log) < 0.5);
//! ```

mod json;
mod log;
mod replay;
mod scenario;

pub use json::SyntaxError;
pub use log::{LogError, LogStep, PlanarLog};
pub use replay::{Replay, replay};
pub use scenario::Scenario;
