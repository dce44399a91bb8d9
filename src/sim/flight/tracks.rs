//! Feature-level simulation: what a corner tracker would report about the warehouse's checker
//! corners, for testing the estimators in isolation. Each track follows one landmark with
//! pixel noise, starts some time after the corner comes into view, lives a random time or until
//! the corner leaves the view or is occluded, and is re-detected later under a new id (the
//! tracker cannot know it saw the corner before). Updates are asynchronous: every track has its
//! own phase within the update period.

use alloc::vec;
use alloc::vec::Vec;

use super::trajectory::Trajectory;
use super::warehouse::Warehouse;
use crate::estimate::camera::PinholeCamera;
use crate::estimate::track::TrackUpdate;
use crate::event::{TimeDelta, Timestamp};
use crate::rng::SeededRng;

/// How the simulated tracker behaves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackModel {
    /// Updates per second of each track. Default 100.
    pub rate_hz: f64,
    /// Pixel noise of an update (per axis), px. Default 0.5.
    pub sigma_px: f64,
    /// Probability that an update is an outlier (a jump to a wrong position within
    /// ± `outlier_px`). Default 0.01.
    pub outlier_probability: f64,
    /// Size of outlier jumps, px. Default 10.
    pub outlier_px: f64,
    /// Mean delay before a visible corner is detected, s. Default 0.05.
    pub detection_delay_s: f64,
    /// Mean lifetime of a track, s (exponential). Default 1.5.
    pub mean_lifetime_s: f64,
    /// Tracks alive at once at most (the tracker's budget). Default 60.
    pub max_tracks: usize,
    /// Farthest detectable corner, m. Default 9.
    pub max_depth: f64,
    /// Closest border distance of a tracked corner, px. Default 3.
    pub border_px: f64,
}

impl Default for TrackModel {
    fn default() -> Self {
        TrackModel {
            rate_hz: 100.0,
            sigma_px: 0.5,
            outlier_probability: 0.01,
            outlier_px: 10.0,
            detection_delay_s: 0.05,
            mean_lifetime_s: 1.5,
            max_tracks: 60,
            max_depth: 9.0,
            border_px: 3.0,
        }
    }
}

/// Where landmark `index` appears from the camera at time `ts`, if it is trackable.
fn observe(
    warehouse: &Warehouse,
    trajectory: &Trajectory,
    camera: &PinholeCamera,
    model: &TrackModel,
    index: usize,
    ts: f64,
) -> Option<(f64, f64)> {
    let p = trajectory.position(ts, 0);
    let r = trajectory.rotation(ts);
    let x = &warehouse.landmarks[index].position;
    let c = r.inverse() * (x - p);
    if !(c.z > 0.3 && c.z < model.max_depth) {
        return None;
    }
    let (u, v) = camera.project(&c)?;
    if !camera.contains(u, v, model.border_px) || !warehouse.visible(&p, index) {
        return None;
    }
    Some((u, v))
}

#[derive(Clone, Copy, Debug)]
struct Live {
    id: u32,
    phase_us: i64,
    end: f64,
}

/// The track updates of a flight from `start` for `duration`, sorted by time, and for each
/// track id the landmark it follows (`truth[id]`).
pub fn simulate(
    warehouse: &Warehouse,
    trajectory: &Trajectory,
    camera: &PinholeCamera,
    model: &TrackModel,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> (Vec<TrackUpdate>, Vec<u32>) {
    let mut rng = SeededRng::new(seed ^ 0x5452_4143_4b53);
    let period_us = libm::round(1e6 / model.rate_hz) as i64;
    let n_lm = warehouse.landmarks.len();
    let mut live: Vec<Option<Live>> = vec![None; n_lm];
    let mut truth = Vec::new();
    let mut out = Vec::new();
    let mut alive = 0usize;
    let p_detect = 1.0 - libm::exp(-(period_us as f64 * 1e-6) / model.detection_delay_s);
    let ticks = duration.as_micros() / period_us;
    for k in 0..=ticks {
        let tick_us = k * period_us;
        let ts = (start - Timestamp(0)).as_secs_f64() + tick_us as f64 * 1e-6;
        for (i, slot) in live.iter_mut().enumerate() {
            match *slot {
                Some(l) => {
                    let t_us = tick_us + l.phase_us;
                    let te = (start - Timestamp(0)).as_secs_f64() + t_us as f64 * 1e-6;
                    let seen = if te < l.end && t_us <= duration.as_micros() {
                        observe(warehouse, trajectory, camera, model, i, te)
                    } else {
                        None
                    };
                    match seen {
                        Some((u, v)) => {
                            let (mut x, mut y) = (
                                u + rng.normal() * model.sigma_px,
                                v + rng.normal() * model.sigma_px,
                            );
                            if rng.chance(model.outlier_probability) {
                                x += (rng.unit() * 2.0 - 1.0) * model.outlier_px;
                                y += (rng.unit() * 2.0 - 1.0) * model.outlier_px;
                            }
                            out.push(TrackUpdate {
                                id: l.id,
                                t: start + TimeDelta(t_us),
                                x,
                                y,
                            });
                        }
                        None => {
                            *slot = None;
                            alive -= 1;
                        }
                    }
                }
                None => {
                    if alive < model.max_tracks
                        && rng.chance(p_detect)
                        && observe(warehouse, trajectory, camera, model, i, ts).is_some()
                    {
                        let id = truth.len() as u32;
                        truth.push(i as u32);
                        *slot = Some(Live {
                            id,
                            phase_us: rng.below(period_us as u64) as i64,
                            end: ts + 0.2 + rng.exponential(1.0 / model.mean_lifetime_s),
                        });
                        alive += 1;
                    }
                }
            }
        }
    }
    out.sort_by_key(|u| (u.t, u.id));
    (out, truth)
}
