//! `evstream run DIR --pipeline vio --trajectory FILE`: visual-inertial pose estimation over a
//! recording directory in the ECD layout, written as a TUM trajectory (`t x y z qx qy qz qw`).
//!
//! Parameters: `vio(estimator=pf|ekf|imu, particles=64, seed=1, resampling=systematic,
//! tracks=file|events)`.
//!
//! - `tracks=file` (the default, what `--pipeline vio` has always done): the feature tracks are
//!   read from the directory's `tracks.txt` (`t[s] id x y`, written by `evstream sim flight`);
//!   without it the pf and ekf estimators fail with an error saying how to get tracks.
//! - `tracks=events`: the whole chain `events.txt → fa_harris → tracker → estimator`: the
//!   tracks are made from the events by FA-Harris and the tracker of Algorithm 2
//!   ([`evstream::estimate::events`], `n^T = 200`), and `tracks.txt` is not read. Their
//!   parameters can be set with `tracker_n`, `tracker_nu`, `tracker_radius`, `tracker_d`,
//!   `filter_us` and `threshold` (only with `tracks=events`). Track ids are bound to landmarks
//!   as that module documents (re-identification of mature landmarks and, with the map of
//!   `EventTrackPresets`, track stitching onto recently seen immature ones; else a
//!   new landmark).
//!
//! `estimator=imu` (dead reckoning) uses no tracks, so it runs on any directory with `imu.txt`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::ekf::{EkfParams, ekf_stage};
use evstream::estimate::events::{EventTrackPresets, EventTrackerParams, tracks_from_events};
use evstream::estimate::imu::{NavState, level_from_accel};
use evstream::estimate::pf::resample::Resampling;
use evstream::estimate::pf::{PfParams, imu_only_pf_stage, pf_stage};
use evstream::estimate::track::{TrackUpdate, merge_inputs};
use evstream::estimate::vio::{PoseEstimate, VioParams};
use evstream::event::{Event, ImuSample, Pose, SensorSize, TimeDelta, Timestamp};
use evstream::io::ecd::{EcdDir, EcdReader, GroundTruthReader, ImuReader, write_poses};
use evstream::io::tracks::TrackReader;
use evstream::metrics::trajectory3d as metrics;
use evstream::spec::StageSpec;
use evstream::stage::Stage;
use nalgebra::Vector3;

use crate::CliError;

/// The name of the feature-track file of the layout.
pub(crate) const TRACKS: &str = "tracks.txt";

fn read_all<T, I>(path: &Path, reader: I) -> Result<Vec<T>, CliError>
where
    I: Iterator<Item = Result<Vec<T>, evstream::io::ReadError>>,
{
    let mut out = Vec::new();
    for packet in reader {
        out.extend(packet.map_err(|e| CliError::data(format!("{}: {e}", path.display())))?);
    }
    Ok(out)
}

/// Runs the `vio` preset; `spec` is its parsed stage spec.
pub(crate) fn run(
    input: Option<&Path>,
    spec: &StageSpec,
    sensor: Option<SensorSize>,
    trajectory: Option<&Path>,
) -> Result<(), CliError> {
    let Some(dir_path) = input.filter(|p| p.is_dir()) else {
        return Err(CliError::usage(
            "--pipeline vio needs a recording directory in the ECD layout (events.txt, imu.txt, calib.txt)",
        ));
    };
    let Some(trajectory) = trajectory else {
        return Err(CliError::usage("--pipeline vio needs --trajectory FILE"));
    };
    let mut estimator = "pf".to_string();
    let mut pf = PfParams::default();
    let mut from_events = false;
    let mut front = EventTrackerParams::default();
    let mut front_set = None;
    for (k, v) in &spec.params {
        let bad = || CliError::usage(format!("vio: `{k}={v}` is not valid"));
        match k.as_str() {
            "estimator" if ["pf", "ekf", "imu"].contains(&v.as_str()) => estimator = v.clone(),
            "tracks" if ["file", "events"].contains(&v.as_str()) => from_events = v == "events",
            "tracker_n" => front.tracker.buffer = v.parse().map_err(|_| bad())?,
            "tracker_nu" => front.tracker.nu = v.parse().map_err(|_| bad())?,
            "tracker_radius" => front.tracker.radius = v.parse().map_err(|_| bad())?,
            "tracker_d" => front.tracker.max_distance = v.parse().map_err(|_| bad())?,
            "filter_us" => {
                front.corners.filter = TimeDelta(v.parse().map_err(|_| bad())?);
            }
            "threshold" => front.corners.threshold = v.parse().map_err(|_| bad())?,
            "particles" => pf.particles = v.parse().map_err(|_| bad())?,
            "seed" => pf.seed = v.parse().map_err(|_| bad())?,
            "resampling" => pf.resampling = v.parse::<Resampling>().map_err(|_| bad())?,
            _ => {
                return Err(CliError::usage(format!(
                    "vio has no parameter `{k}={v}` (it has: estimator=pf|ekf|imu, particles, seed, \
                     resampling, tracks=file|events, and with tracks=events: tracker_n, \
                     tracker_nu, tracker_radius, tracker_d, filter_us, threshold)"
                )));
            }
        }
        if k.starts_with("tracker_") || k == "filter_us" || k == "threshold" {
            front_set = Some(k.clone());
        }
    }
    if let (false, Some(k)) = (from_events, &front_set) {
        return Err(CliError::usage(format!(
            "vio: `{k}` sets the event front end, which only runs with tracks=events"
        )));
    }
    front
        .validate()
        .map_err(|e| CliError::usage(e.to_string()))?;
    let dir = EcdDir::open(dir_path).map_err(|e| CliError::input(dir_path, e))?;
    let Some(imu_path) = dir.imu_path() else {
        return Err(CliError::usage(format!(
            "{}: --pipeline vio needs imu.txt (IMU samples `t ax ay az gx gy gz`)",
            dir_path.display()
        )));
    };
    let tracks_path = dir.root().join(TRACKS);
    let need_tracks = estimator != "imu";
    if need_tracks && !from_events && !tracks_path.is_file() {
        return Err(CliError::usage(format!(
            "{}: no {TRACKS}. The vio preset reads feature tracks from {TRACKS} by default \
             (`t[s] id x y` per line, as `evstream sim flight` writes it). Provide it, make the \
             tracks from events.txt with the corner detector and feature tracker stages \
             (features::fa_harris -> features::tracker -> vio: `--pipeline 'vio(tracks=events)'`), \
             or run the IMU-only estimator \
             (`--pipeline 'vio(estimator=imu)'`, dead reckoning, needs no tracks).",
            dir_path.display()
        )));
    }
    let calib = match dir.calibration() {
        Some(c) => {
            c.map_err(|e| CliError::data(format!("{}: calib.txt: {e}", dir_path.display())))?
        }
        None => {
            return Err(CliError::usage(format!(
                "{}: --pipeline vio needs calib.txt (fx fy cx cy k1 k2 p1 p2 k3)",
                dir_path.display()
            )));
        }
    };
    let sensor = sensor.unwrap_or(SensorSize::DAVIS240);
    let camera = PinholeCamera {
        fx: calib.fx,
        fy: calib.fy,
        cx: calib.cx,
        cy: calib.cy,
        distortion: calib.distortion,
        width: sensor.width(),
        height: sensor.height(),
    };
    let imu: Vec<ImuSample> = read_all(
        &imu_path,
        ImuReader::open(&imu_path).map_err(|e| CliError::input(&imu_path, e))?,
    )?;
    // The IMU-only estimator ignores tracks: they are not read, and need not exist.
    let mut events_read = None;
    let tracks: Vec<TrackUpdate> = if need_tracks && from_events {
        let events_path = dir.events_path();
        let events: Vec<Event> = read_all(
            &events_path,
            EcdReader::open(&events_path).map_err(|e| CliError::input(&events_path, e))?,
        )?;
        events_read = Some(events.len());
        tracks_from_events(&events, sensor, &front).map_err(|e| CliError::usage(e.to_string()))?
    } else if need_tracks {
        read_all(
            &tracks_path,
            TrackReader::open(&tracks_path).map_err(|e| CliError::input(&tracks_path, e))?,
        )?
    } else {
        Vec::new()
    };
    if imu.is_empty() {
        return Err(CliError::data(format!(
            "{}: no IMU samples",
            imu_path.display()
        )));
    }
    let groundtruth: Option<Vec<Pose>> = match dir.groundtruth_path() {
        Some(p) => Some(read_all(
            &p,
            GroundTruthReader::open(&p).map_err(|e| CliError::input(&p, e))?,
        )?),
        None => None,
    };
    let t0 = imu[0].t;
    let (initial, init_source) = initial_state(&imu[0], groundtruth.as_deref(), t0);
    let inputs = merge_inputs(&imu, &tracks);
    let mut vio = VioParams::default();
    if from_events {
        // Track stitching for the tracker's short tracks and the shared MSCKF's pixel noise
        // for them.
        EventTrackPresets::default().apply(&mut vio, &mut pf.slam);
    }
    let mut out: Vec<PoseEstimate> = Vec::with_capacity(inputs.len() / 50 + 16);
    let started = std::time::Instant::now();
    let updates = match estimator.as_str() {
        "ekf" => {
            let mut s = ekf_stage(EkfParams::default(), vio, camera, initial, t0)
                .map_err(|e| CliError::usage(e.to_string()))?;
            s.process(&inputs, &mut out);
            s.flush(&mut out);
            s.vio_stats().updates
        }
        "imu" => {
            let mut s = imu_only_pf_stage(pf, vio, camera, initial, t0)
                .map_err(|e| CliError::usage(e.to_string()))?;
            s.process(&inputs, &mut out);
            s.flush(&mut out);
            0
        }
        _ => {
            let mut s = pf_stage(pf, vio, camera, initial, t0)
                .map_err(|e| CliError::usage(e.to_string()))?;
            s.process(&inputs, &mut out);
            s.flush(&mut out);
            s.vio_stats().updates
        }
    };
    let wall = started.elapsed().as_secs_f64();
    let poses: Vec<Pose> = out.iter().map(PoseEstimate::pose).collect();
    write_trajectory(trajectory, &poses)?;
    let source = match events_read {
        Some(n) => format!(
            "{n} events -> fa_harris -> tracker -> {} track updates",
            tracks.len()
        ),
        None => format!("{} track updates", tracks.len()),
    };
    let mut summary = format!(
        "{}: {} IMU samples, {source} -> vio({estimator}) -> {} poses ({updates} updates) \
         in {wall:.3} s; start {init_source}; trajectory {}",
        dir_path.display(),
        imu.len(),
        poses.len(),
        trajectory.display()
    );
    if let Some(gt) = &groundtruth {
        let pairs = metrics::associate(&poses, gt);
        if !pairs.is_empty() {
            summary += &format!(
                "; vs groundtruth.txt: position RMSE {:.2} cm, orientation RMSE {:.3}°, ATE {:.2} cm",
                metrics::position_rmse(&pairs) * 100.0,
                metrics::orientation_rmse_deg(&pairs),
                metrics::ate_rmse(&pairs) * 100.0
            );
        }
    }
    eprintln!("{summary}");
    Ok(())
}

/// The initial state: the ground truth's pose and velocity at the first IMU sample when the
/// directory has a `groundtruth.txt`, else a static alignment (level from the first
/// accelerometer reading, at the origin, at rest).
fn initial_state(
    first: &ImuSample,
    gt: Option<&[Pose]>,
    t0: Timestamp,
) -> (NavState, &'static str) {
    if let Some(gt) = gt {
        if let Some(p) = metrics::interpolate(gt, t0) {
            let later = metrics::interpolate(gt, t0 + evstream::event::TimeDelta::from_millis(10));
            let v = later.map_or(Vector3::zeros(), |l| (l.position - p.position) / 0.01);
            return (NavState::from_pose(&p, v), "from groundtruth.txt");
        }
    }
    let q = level_from_accel(&first.accel).unwrap_or_default();
    (
        NavState {
            q,
            ..NavState::default()
        },
        "static alignment (no ground truth)",
    )
}

fn write_trajectory(path: &Path, poses: &[Pose]) -> Result<(), CliError> {
    let file = File::create(path).map_err(|e| CliError::output(path, e))?;
    let mut w = BufWriter::new(file);
    write_poses(&mut w, poses)
        .and_then(|_| w.flush())
        .map_err(|e| CliError::output(path, e))
}
