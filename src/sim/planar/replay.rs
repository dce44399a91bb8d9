//! Running a FastSLAM filter over a [`PlanarLog`] and judging it against the log's ground truth.

use alloc::vec::Vec;

use nalgebra::Vector2;

use super::log::PlanarLog;
use crate::estimate::fastslam::{FastSlam, FastSlamParams, FastSlamStats, PoseEstimate};
use crate::metrics::trajectory::{angle_rmse, nees, position_rmse};
use crate::params::ParamError;

/// The filter's estimates over a log: the initial pose, then one per step.
#[derive(Clone, Debug)]
pub struct Replay {
    /// `steps + 1` estimates, the initial (known) pose first.
    pub estimates: Vec<PoseEstimate>,
    /// The filter after the last step.
    pub filter: FastSlam,
}

/// Runs a filter with `params` and `seed` over `log`: every step is one
/// [`FastSlam::predict`] with the noisy control `ud`, one [`FastSlam::incorporate`] of the
/// step's observations, the step's estimate — from the weighted particle set, before
/// resampling, its lower-variance form — and [`FastSlam::resample_if_degenerate`].
pub fn replay(log: &PlanarLog, params: FastSlamParams, seed: u64) -> Result<Replay, ParamError> {
    let mut filter = FastSlam::new(params, log.initial_pose, seed)?;
    let mut estimates = Vec::with_capacity(log.steps.len() + 1);
    estimates.push(PoseEstimate {
        mean: log.initial_pose,
        cov: nalgebra::Matrix3::zeros(),
    });
    for step in &log.steps {
        filter.predict(&step.ud, log.dt);
        let observed = filter.incorporate(&step.z);
        estimates.push(filter.estimate());
        if observed {
            filter.resample_if_degenerate();
        }
    }
    Ok(Replay { estimates, filter })
}

impl Replay {
    /// What the filter did.
    pub fn stats(&self) -> &FastSlamStats {
        self.filter.stats()
    }

    /// Position RMSE over every state, the initial one included, m. `log` must be the one
    /// replayed.
    pub fn position_rmse(&self, log: &PlanarLog) -> f64 {
        let est: Vec<Vector2<f64>> = self.estimates.iter().map(|e| e.mean.xy()).collect();
        let truth: Vec<Vector2<f64>> = log.truth().iter().map(|t| t.xy()).collect();
        position_rmse(&est, &truth).unwrap_or(f64::NAN)
    }

    /// Heading RMSE over every state, the initial one included, rad.
    pub fn yaw_rmse(&self, log: &PlanarLog) -> f64 {
        let est: Vec<f64> = self.estimates.iter().map(|e| e.mean[2]).collect();
        let truth: Vec<f64> = log.truth().iter().map(|t| t[2]).collect();
        angle_rmse(&est, &truth).unwrap_or(f64::NAN)
    }

    /// NEES of the pose `[x, y, θ]` at every state (`None` where the covariance is not
    /// positive definite — always at the known initial pose).
    pub fn nees(&self, log: &PlanarLog) -> Vec<Option<f64>> {
        self.estimates
            .iter()
            .zip(log.truth())
            .map(|(e, t)| {
                let mut d = e.mean - t;
                d[2] = crate::estimate::fastslam::model::wrap_angle(d[2]);
                nees(&d, &e.cov)
            })
            .collect()
    }
}
