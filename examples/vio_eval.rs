//! Evaluation of the visual-inertial estimators on simulated warehouse flights (paper 000
//! §4.1): the particle filter with N = 16, 32, 64, 128 particles, the error-state EKF and the
//! IMU-only particle filter, on the same flights, observations and landmark-map policy.
//!
//! ```text
//! cargo run --release --example vio_eval                 # evaluation flights: seeds 1–10
//! cargo run --release --example vio_eval -- --tuning     # tuning flights: seeds 1001–1010
//! cargo run --release --example vio_eval -- --seeds 1-3 --duration 10
//! cargo run --release --example vio_eval -- --known-map     # localisation against the true map
//! cargo run --release --example vio_eval -- --shared-map    # PF on the shared map (no per-particle maps)
//! cargo run --release --example vio_eval -- --fastslam1    # per-particle maps, IMU proposal (KDE weight)
//! cargo run --release --example vio_eval -- --fastslam1 --slam-likelihood gaussian  # ... product weight
//! cargo run --release --example vio_eval -- --from-events   # the whole event chain (see below)
//! cargo run --release --example vio_eval -- --warehouse 3     # another warehouse layout (default 0)
//! cargo run --release --example vio_eval -- --camera 346x260  # another sensor, same field of view
//! ```
//!
//! `--from-events` runs the whole chain of paper 000 instead of the simulator's feature-level
//! tracks: the flight's DVS events (`Flight::events`, 240 × 180 or `--camera`) → FA-Harris → the tracker of
//! Algorithm 2 (`estimate::events`, default parameters) → the estimators, with the map's track
//! stitching and 1 px MSCKF noise (`estimate::events::EventTrackPresets`). It also prints what
//! the tracks look like: how many, how long, and how many updates lie within 1, 2 and 3 px of
//! the true projection of some checker corner (all corners in front of the camera and on the
//! image are candidates; occlusion is ignored, which can only raise the rate).
//!
//! Parameters were chosen on the tuning flights only; the evaluation seeds were not used for
//! any choice. Prints one line per flight and estimator, then the summary table of the README
//! (position RMSE in cm without alignment — every estimator starts from the true initial pose
//! and velocity — orientation RMSE in degrees, ATE after rigid alignment, average position NEES
//! with its 95 % bounds, wall time of the whole run per measurement update in this build —
//! the per-update figure to quote is `benches/pf.rs`).

use std::time::Instant;

mod common;

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::ekf::msckf::{MsckfParams, MsckfStats, msckf_stage};
use evstream::estimate::ekf::{EkfParams, ekf_stage};
use evstream::estimate::events::{EventTrackPresets, EventTrackerParams, tracks_from_events};
use evstream::estimate::pf::slam::{SlamLikelihood, SlamParams};
use evstream::estimate::pf::{PfParams, imu_only_pf_stage, pf_stage};
use evstream::estimate::track::{TrackUpdate, VioInput, merge_inputs};
use evstream::estimate::vio::{PoseEstimate, VioFilter, VioParams, VioStage};
use evstream::event::{Pose, SensorSize, TimeDelta};
use evstream::metrics::trajectory3d as m;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::Stage;
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Copy, Debug)]
enum Kind {
    Pf(usize),
    Ekf,
    Msckf,
    ImuOnly,
}

impl Kind {
    fn label(&self) -> String {
        match self {
            Kind::Pf(n) => format!("PF N={n}"),
            Kind::Ekf => "EKF".into(),
            Kind::Msckf => "MSCKF-EKF".into(),
            Kind::ImuOnly => "IMU-only PF (N=64)".into(),
        }
    }
}

struct Run {
    rmse_cm: f64,
    rot_deg: f64,
    ate_cm: f64,
    nees: f64,
    us_per_update: f64,
    cpu_us_per_update: f64,
}

/// Runs a VIO stage over the whole flight (its map seeded with the true landmarks first when
/// `known_map`), returning when processing started and the number of filter updates.
fn run_stage<F: VioFilter>(
    mut s: VioStage<F>,
    flight: &Flight,
    known_map: bool,
    inputs: &[VioInput],
    out: &mut Vec<PoseEstimate>,
    stats: impl Fn(&F) -> Option<MsckfStats>,
) -> (Instant, u64, Option<MsckfStats>) {
    if known_map {
        for l in &flight.warehouse.landmarks {
            s.map_mut().insert_known(l.position, 0.002);
        }
    }
    let started = Instant::now();
    if std::env::var("VIO_ASSOC").is_ok() {
        // Association against the ground truth: the true landmark of every track update
        // whose track is bound to a map landmark, against the first true landmark of that
        // landmark (slot, serial).
        let mut first = std::collections::HashMap::new();
        let (mut total, mut wrong) = (0u64, 0u64);
        let mut bad = std::collections::HashSet::new();
        let mut last = std::collections::HashMap::new();
        let (mut revisits, mut revisits_wrong) = (0u64, 0u64);
        let oracle = std::env::var("VIO_ASSOC").is_ok_and(|v| v == "oracle");
        let mut dropped = std::collections::HashSet::new();
        for i in 0..inputs.len() {
            if let VioInput::Track(u) = &inputs[i]
                && dropped.contains(&u.id)
            {
                continue;
            }
            s.process(&inputs[i..=i], out);
            if let VioInput::Track(u) = &inputs[i]
                && let Some(idx) = s.map().track_binding(u.id)
                && let Some((serial, _)) = s.map().slot_info(idx)
            {
                let truth = flight.track_landmarks[u.id as usize];
                let f = *first.entry((idx, serial)).or_insert(truth);
                let prev = last.insert((idx, serial), u.t.0).unwrap_or(u.t.0);
                if u.t.0 - prev >= 1_000_000 {
                    revisits += 1;
                    if f != truth {
                        revisits_wrong += 1;
                    }
                }
                total += 1;
                if f != truth {
                    if oracle {
                        dropped.insert(u.id);
                    }
                    wrong += 1;
                    bad.insert((idx, serial));
                }
            }
        }
        println!(
            "assoc: {wrong} of {total} bound track updates on a landmark first bound to another true corner; {} of {} landmarks; revisits after >= 1 s: {revisits}, {revisits_wrong} wrong",
            bad.len(),
            first.len()
        );
    } else {
        s.process(inputs, out);
    }
    s.flush(out);
    if std::env::var("VIO_MAP_STATS").is_ok() {
        eprintln!("map {:?}", s.map().stats());
    }
    (started, s.vio_stats().updates, stats(s.filter()))
}

fn run(
    kind: Kind,
    flight: &Flight,
    tracks: &[TrackUpdate],
    seed: u64,
    known_map: bool,
    slam: SlamParams,
    from_events: bool,
) -> Run {
    let inputs = merge_inputs(&flight.imu, tracks);
    let cam = flight.config.camera;
    let init = flight.initial_state();
    let t0 = flight.imu[0].t;
    let mut vio = VioParams::default();
    if from_events {
        vio.map = EventTrackPresets::default().map;
    }
    // Tuning overrides (tuning flights only): the map's track stitching window and handover
    // (ms) and re-identification gate (px); VIO_MAP_STATS prints the map's counts per run.
    if let Ok(v) = std::env::var("VIO_MAP_STITCH_MS") {
        vio.map.stitch_window = TimeDelta::from_millis(v.parse().expect("VIO_MAP_STITCH_MS"));
    }
    if let Ok(v) = std::env::var("VIO_MAP_HANDOVER_MS") {
        vio.map.handover =
            TimeDelta::from_micros((v.parse::<f64>().expect("VIO_MAP_HANDOVER_MS") * 1e3) as i64);
    }
    env_set("VIO_MAP_GATE_PX", &mut vio.map.association_gate_px);
    let mut out: Vec<PoseEstimate> = Vec::with_capacity(4096);
    let started;
    let updates;
    let mut msckf_stats: Option<MsckfStats> = None;
    let cpu0 = common::thread_cpu_ns();
    match kind {
        Kind::Pf(n) => {
            let mut params = PfParams {
                particles: n,
                seed,
                slam,
                ..PfParams::default()
            };
            // Tuning only: the particles' bias random walks (`PfParams::sigma_gyro_bias`,
            // `sigma_accel_bias`), which the SLAM roughening (VIO_SLAM_ROUGHEN) leaves on.
            env_set("VIO_PF_SBG", &mut params.sigma_gyro_bias);
            env_set("VIO_PF_SBA", &mut params.sigma_accel_bias);
            let s = pf_stage(params, vio, cam, init, t0).unwrap();
            let stats;
            (started, updates, stats) = run_stage(s, flight, known_map, &inputs, &mut out, |f| {
                f.particle_maps().and_then(|m| m.msckf()).map(|m| m.stats())
            });
            msckf_stats = stats;
        }
        Kind::ImuOnly => {
            let params = PfParams {
                seed,
                ..PfParams::default()
            };
            let mut s = imu_only_pf_stage(params, vio, cam, init, t0).unwrap();
            started = Instant::now();
            s.process(&inputs, &mut out);
            s.flush(&mut out);
            updates = out.len() as u64;
        }
        Kind::Msckf => {
            let mut p = msckf_from_env(if from_events {
                EventTrackPresets::default().msckf
            } else {
                MsckfParams::default()
            });
            env_set("VIO_MSCKF_WINDOW", &mut p.window);
            env_set("VIO_MSCKF_EVERY", &mut p.clone_every);
            let s = msckf_stage(p, vio, cam, init, t0).unwrap();
            let stats;
            (started, updates, stats) =
                run_stage(s, flight, known_map, &inputs, &mut out, |f| Some(f.stats()));
            msckf_stats = stats;
        }
        Kind::Ekf => {
            let s = ekf_stage(EkfParams::default(), vio, cam, init, t0).unwrap();
            (started, updates, _) = run_stage(s, flight, known_map, &inputs, &mut out, |_| None);
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let cpu = (common::thread_cpu_ns() - cpu0) * 1e-9;
    let est: Vec<Pose> = out.iter().map(|e| e.pose()).collect();
    let pairs: Vec<(Pose, Pose)> = est.iter().map(|e| (*e, flight.pose_at(e.t))).collect();
    let mut nees_sum = 0.0;
    let mut nees_n = 0usize;
    for (e, (_, g)) in out.iter().zip(&pairs) {
        let err = e.state.p - g.position;
        let cov = e.covariance.fixed_view::<3, 3>(0, 0).into_owned();
        let (ed, cd) = (
            DVector::from_column_slice(err.as_slice()),
            DMatrix::from_column_slice(3, 3, cov.as_slice()),
        );
        if let Some(v) = m::nees(&ed, &cd) {
            nees_sum += v;
            nees_n += 1;
        }
    }
    if std::env::var("VIO_TRACE").is_ok() {
        trace(kind, seed, &out, &pairs, msckf_stats);
    }
    Run {
        rmse_cm: m::position_rmse(&pairs) * 100.0,
        rot_deg: m::orientation_rmse_deg(&pairs),
        ate_cm: m::ate_rmse(&pairs) * 100.0,
        nees: nees_sum / nees_n.max(1) as f64,
        us_per_update: wall * 1e6 / updates.max(1) as f64,
        cpu_us_per_update: cpu * 1e6 / updates.max(1) as f64,
    }
}

/// Sets `*target` from the environment variable `name` when it is set (a tuning knob; a value
/// that does not parse stops the run with the variable's name).
fn env_set<T: std::str::FromStr>(name: &str, target: &mut T)
where
    T::Err: std::fmt::Debug,
{
    if let Ok(v) = std::env::var(name) {
        *target = v.parse().expect(name);
    }
}

/// The tuning knobs of an MSCKF (the MSCKF-EKF and the PF's shared part), from environment
/// variables (tuning flights only): VIO_MSCKF_MATURE, VIO_MSCKF_SLAM, VIO_MSCKF_SLAM_MINOBS,
/// VIO_MSCKF_SLAM_NOFEJ, VIO_MSCKF_SLAM_RSIGMA, VIO_MSCKF_SLAM_MISSES, VIO_MSCKF_PX (pixel
/// noise), VIO_MSCKF_GATE (gate probability), VIO_MSCKF_TRI_PX, VIO_MSCKF_OUTLIER_PX (`inf`:
/// off), VIO_MSCKF_KEEP, VIO_MSCKF_KEEP_UPDATES, VIO_MSCKF_KEEP_FRAMES, VIO_MSCKF_IMU_FEJ (0/1).
fn msckf_from_env(mut p: MsckfParams) -> MsckfParams {
    let var = |k: &str| std::env::var(k).ok();
    if var("VIO_MSCKF_MATURE").is_some() {
        p.use_mature = true;
    }
    env_set("VIO_MSCKF_SLAM", &mut p.slam_features);
    env_set("VIO_MSCKF_SLAM_MINOBS", &mut p.slam_min_observations);
    if var("VIO_MSCKF_SLAM_NOFEJ").is_some() {
        p.slam_first_estimates = false;
    }
    env_set("VIO_MSCKF_SLAM_RSIGMA", &mut p.slam_max_relative_sigma);
    env_set("VIO_MSCKF_SLAM_MISSES", &mut p.slam_max_misses);
    env_set("VIO_MSCKF_PX", &mut p.ekf.pixel_sigma);
    env_set("VIO_MSCKF_GATE", &mut p.gate_probability);
    env_set("VIO_MSCKF_TRI_PX", &mut p.triangulation_px);
    env_set("VIO_MSCKF_OUTLIER_PX", &mut p.feature_outlier_px);
    env_set("VIO_MSCKF_KEEP", &mut p.slam_keepers);
    env_set("VIO_MSCKF_KEEP_UPDATES", &mut p.slam_keep_min_updates);
    env_set("VIO_MSCKF_KEEP_FRAMES", &mut p.slam_keep_frames);
    if let Some(v) = var("VIO_MSCKF_IMU_FEJ") {
        p.imu_first_estimates = v != "0";
    }
    p
}

/// VIO_TRACE: where the error comes from — the position error averaged over 5 s bins (a
/// drift grows, an offset does not), yaw (about gravity) vs tilt RMSE, the pose NEES over
/// time and the MSCKF's counts (SLAM features, their revisits after ≥ 1 s: loop closures).
fn trace(
    kind: Kind,
    seed: u64,
    out: &[PoseEstimate],
    pairs: &[(Pose, Pose)],
    stats: Option<MsckfStats>,
) {
    let per_s = std::env::var("VIO_TRACE").is_ok_and(|v| v == "2");
    let mut bins = [(0.0f64, 0usize); 30];
    let t0 = pairs.first().map_or(0, |(e, _)| e.t.0);
    let (mut yaw2, mut tilt2) = (0.0, 0.0);
    let mut nees_bins = [(0.0f64, 0usize); 30];
    let (w, nb) = if per_s { (1.0, 30) } else { (5.0, 6) };
    for (e, (pe, g)) in out.iter().zip(pairs) {
        let b = (((pe.t.0 - t0) as f64 * 1e-6 / w) as usize).min(nb - 1);
        let err = pe.position - g.position;
        bins[b].0 += err.norm_squared();
        bins[b].1 += 1;
        // World-frame rotation error R_e R_gᵀ: its z component is the yaw about gravity.
        let d = (pe.orientation * g.orientation.inverse()).scaled_axis();
        yaw2 += d.z * d.z;
        tilt2 += d.x * d.x + d.y * d.y;
        let cov = e.covariance.fixed_view::<3, 3>(0, 0).into_owned();
        if let Some(ci) = cov.try_inverse() {
            nees_bins[b].0 += (err.transpose() * ci * err)[0];
            nees_bins[b].1 += 1;
        }
    }
    let n = pairs.len().max(1) as f64;
    let fmt = |v: &[(f64, usize)], sq: bool| {
        v.iter()
            .map(|(s, k)| {
                let m = s / (*k).max(1) as f64;
                if sq {
                    format!("{:.1}", m.sqrt() * 100.0)
                } else {
                    format!("{m:.1}")
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "trace {seed:>4} {:<12} rms cm per 5 s: {}  yaw {:.3}° tilt {:.3}°  nees per 5 s: {}",
        kind.label(),
        fmt(&bins[..nb], true),
        (yaw2 / n).sqrt().to_degrees(),
        (tilt2 / n).sqrt().to_degrees(),
        fmt(&nees_bins[..nb], false)
    );
    if let Some(s) = stats {
        println!(
            "trace {seed:>4} {:<12} slam init {} updates {} revisits {} gated {} marginalised {}; features {} gated {} dropped {}, {} outlier observations removed",
            kind.label(),
            s.slam_initialised,
            s.slam_updates,
            s.slam_revisits,
            s.slam_gated,
            s.slam_marginalised,
            s.features,
            s.features_gated,
            s.features_dropped,
            s.outliers_removed
        );
    }
}

/// Track statistics of the event chain on one flight, printed and returned as
/// `(updates, tracks, median updates per track, median duration s, within 1/2/3 px)`.
fn track_quality(flight: &Flight, tracks: &[TrackUpdate]) -> [f64; 7] {
    use std::collections::HashMap;
    let mut per: HashMap<u32, (usize, i64, i64)> = HashMap::new();
    let cam = flight.config.camera;
    let mut within = [0usize; 3];
    for u in tracks {
        let e = per.entry(u.id).or_insert((0, u.t.0, u.t.0));
        e.0 += 1;
        e.2 = u.t.0;
        let s = u.t.0 as f64 * 1e-6;
        let o = flight.trajectory.position(s, 0);
        let rt = flight.trajectory.rotation(s).inverse();
        let mut best = f64::INFINITY;
        for l in &flight.warehouse.landmarks {
            if let Some((x, y)) = cam.project(&(rt * (l.position - o))) {
                if cam.contains(x, y, 0.0) {
                    best = best.min(((x - u.x).powi(2) + (y - u.y).powi(2)).sqrt());
                }
            }
        }
        for (k, d) in [1.0, 2.0, 3.0].iter().enumerate() {
            if best <= *d {
                within[k] += 1;
            }
        }
    }
    let mut lens: Vec<usize> = per.values().map(|v| v.0).collect();
    let mut durs: Vec<f64> = per.values().map(|v| (v.2 - v.1) as f64 * 1e-6).collect();
    lens.sort_unstable();
    durs.sort_by(f64::total_cmp);
    let n = tracks.len().max(1) as f64;
    [
        tracks.len() as f64,
        per.len() as f64,
        lens.get(lens.len() / 2).copied().unwrap_or(0) as f64,
        durs.get(durs.len() / 2).copied().unwrap_or(0.0),
        within[0] as f64 / n,
        within[1] as f64 / n,
        within[2] as f64 / n,
    ]
}

/// `--camera WxH`: the simulated DVS with `W × H` pixels and the field of view of
/// [`PinholeCamera::DVS240`] (focal length scaled by `W / 240`, principal point centred).
fn scaled_camera(size: &str) -> PinholeCamera {
    let (w, h) = size.split_once('x').expect("--camera WxH");
    let (width, height): (u16, u16) = (
        w.parse().expect("--camera WxH"),
        h.parse().expect("--camera WxH"),
    );
    let base = PinholeCamera::DVS240;
    let f = base.fx * f64::from(width) / f64::from(base.width);
    PinholeCamera {
        fx: f,
        fy: f,
        cx: (f64::from(width) - 1.0) / 2.0,
        cy: (f64::from(height) - 1.0) / 2.0,
        width,
        height,
        ..base
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut seeds: Vec<u64> = (1..=10).collect();
    let mut duration = 30;
    let mut kinds = vec![
        Kind::Pf(16),
        Kind::Pf(32),
        Kind::Pf(64),
        Kind::Pf(128),
        Kind::Ekf,
        Kind::Msckf,
        Kind::ImuOnly,
    ];
    let mut known_map = false;
    let mut slam = SlamParams {
        msckf_base: msckf_from_env(MsckfParams::default()),
        ..SlamParams::default()
    };
    // Tuning overrides (used on the tuning flights only): VIO_SLAM_PX, VIO_SLAM_WRS, VIO_SLAM_TEMP,
    // VIO_SLAM_ANCHOR; VIO_MSCKF_WINDOW, VIO_MSCKF_EVERY, VIO_MSCKF_MATURE,
    // VIO_MSCKF_SLAM_RSIGMA (the MSCKF's).
    env_set("VIO_SLAM_PX", &mut slam.pixel_sigma);
    env_set("VIO_SLAM_ANCHOR", &mut slam.anchor_sigma);
    // The PF's shared MSCKF part: VIO_SLAM_MSCKF=0 (off: the FastSLAM 2.0 pose step),
    // VIO_SLAM_WINDOW, VIO_SLAM_EVERY, VIO_SLAM_NOWEIGH (no weighting by the landmarks).
    if let Ok(v) = std::env::var("VIO_SLAM_MSCKF") {
        slam.msckf = v != "0";
    }
    env_set("VIO_SLAM_WINDOW", &mut slam.msckf_window);
    env_set("VIO_SLAM_EVERY", &mut slam.msckf_every);
    // SLAM features in the MSCKF state (both the PF's shared part and the MSCKF-EKF):
    // VIO_MSCKF_SLAM=L (0: off), VIO_MSCKF_SLAM_MINOBS.
    env_set("VIO_MSCKF_SLAM", &mut slam.msckf_slam_features);
    env_set(
        "VIO_MSCKF_SLAM_MINOBS",
        &mut slam.msckf_slam_min_observations,
    );
    if let Ok(v) = std::env::var("VIO_SLAM_ROUGHEN") {
        let r: Vec<f64> = v
            .split(',')
            .map(|x| x.parse().expect("VIO_SLAM_ROUGHEN=m,deg,m/s"))
            .collect();
        slam.roughen = [r[0], r[1].to_radians(), r[2]];
    }
    if std::env::var("VIO_SLAM_NOWEIGH").is_ok() {
        slam.weigh_mature = false;
    }
    // VIO_SLAM_WEIGH: weigh the particles with their converged landmarks (`weigh_mature`).
    if std::env::var("VIO_SLAM_WEIGH").is_ok() {
        slam.weigh_mature = true;
    }
    if std::env::var("VIO_SLAM_NOMARGINAL").is_ok() {
        slam.marginal_weight = false;
    }
    env_set("VIO_SLAM_TEMP", &mut slam.temperature);
    env_set("VIO_SLAM_WRS", &mut slam.weigh_relative_sigma);
    let mut from_events = false;
    let mut warehouse_seed = 0;
    let mut camera = PinholeCamera::DVS240;
    let mut front = EventTrackerParams::default();
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--known-map" => known_map = true,
            "--shared-map" => slam.per_particle = false,
            "--fastslam1" => slam.pose_proposal = false,
            "--slam-likelihood" => {
                i += 1;
                slam.likelihood = match args[i].as_str() {
                    "kde" => SlamLikelihood::Kde,
                    "gaussian" => SlamLikelihood::Gaussian,
                    o => panic!("--slam-likelihood kde|gaussian, not {o}"),
                };
            }
            "--from-events" => from_events = true,
            "--warehouse" => {
                i += 1;
                warehouse_seed = args[i].parse().expect("--warehouse SEED");
            }
            "--camera" => {
                i += 1;
                camera = scaled_camera(&args[i]);
            }
            "--tracker-n" => {
                i += 1;
                front.tracker.buffer = args[i].parse().expect("--tracker-n FEATURES");
            }
            "--tracker-d" => {
                i += 1;
                front.tracker.max_distance = args[i].parse().expect("--tracker-d PIXELS");
            }
            "--tuning" => seeds = (1001..=1010).collect(),
            "--seeds" => {
                i += 1;
                let (a, b) = args[i].split_once('-').expect("--seeds A-B");
                seeds = (a.parse().unwrap()..=b.parse().unwrap()).collect();
            }
            "--duration" => {
                i += 1;
                duration = args[i].parse().expect("--duration SECONDS");
            }
            "--only" => {
                i += 1;
                kinds = args[i]
                    .split(',')
                    .map(|k| match k {
                        "ekf" => Kind::Ekf,
                        "msckf" => Kind::Msckf,
                        "imu" => Kind::ImuOnly,
                        n => Kind::Pf(n.parse().expect("--only 64,ekf,msckf,imu")),
                    })
                    .collect();
            }
            other => panic!("unknown argument {other}"),
        }
        i += 1;
    }
    if from_events {
        // The event front end's tracks: the shared MSCKF's pixel noise of the presets.
        slam.msckf_base = msckf_from_env(EventTrackPresets::default().msckf);
    }
    println!(
        "flights: seeds {:?}, {duration} s each, warehouse seed {warehouse_seed}, camera {}×{} \
         (f = {:.1} px), PF maps {:?}, {}",
        seeds,
        camera.width,
        camera.height,
        camera.fx,
        slam,
        if known_map {
            "localisation against the known landmark map"
        } else {
            "SLAM (map built from the tracks)"
        }
    );
    println!(
        "tracks: {}",
        if from_events {
            format!(
                "from the DVS events: fa_harris -> tracker ({:?}, {:?})",
                front.corners, front.tracker
            )
        } else {
            "feature-level simulation (Flight::tracks)".to_string()
        }
    );
    let mut quality: Vec<[f64; 7]> = Vec::new();
    let mut table: Vec<Vec<Run>> = kinds.iter().map(|_| Vec::new()).collect();
    for &seed in &seeds {
        let flight = Flight::generate(&FlightConfig {
            duration: TimeDelta::from_secs(duration),
            warehouse_seed,
            camera,
            ..FlightConfig::new(seed)
        });
        let tracks = if from_events {
            let events = flight.events();
            let tracks = tracks_from_events(
                &events,
                SensorSize::new(camera.width, camera.height).expect("--camera WxH: positive"),
                &front,
            )
            .unwrap();
            let q = track_quality(&flight, &tracks);
            println!(
                "seed {seed:>4} events {} -> track updates {} ({:.0}/s), tracks {}, median {} updates and {:.3} s per track; updates within 1/2/3 px of a true corner: {:.1} / {:.1} / {:.1} %",
                events.len(),
                q[0],
                q[0] / duration as f64,
                q[1],
                q[2],
                q[3],
                q[4] * 100.0,
                q[5] * 100.0,
                q[6] * 100.0
            );
            quality.push(q);
            tracks
        } else {
            flight.tracks.clone()
        };
        for (k, kind) in kinds.iter().enumerate() {
            let r = run(*kind, &flight, &tracks, seed, known_map, slam, from_events);
            println!(
                "seed {seed:>4} {:<20} rmse {:>8.2} cm  rot {:>6.3}°  ate {:>8.2} cm  nees {:>9.2}  {:>7.1} µs/update  cpu {:>7.1} µs/update",
                kind.label(),
                r.rmse_cm,
                r.rot_deg,
                r.ate_cm,
                r.nees,
                r.us_per_update,
                r.cpu_us_per_update
            );
            table[k].push(r);
        }
    }
    if !quality.is_empty() {
        let avg = |k: usize| quality.iter().map(|q| q[k]).sum::<f64>() / quality.len() as f64;
        println!(
            "\ntracks (mean over flights): {:.0} updates/s, {:.0} tracks, median {:.1} updates and {:.3} s per track, within 1/2/3 px of a true corner {:.1} / {:.1} / {:.1} %",
            avg(0) / duration as f64,
            avg(1),
            avg(2),
            avg(3),
            avg(4) * 100.0,
            avg(5) * 100.0,
            avg(6) * 100.0
        );
    }
    // The 95 % interval of one 3-dof NEES sample is χ²₃(0.025, 0.975) = 0.216–9.35; a
    // consistent filter's mean NEES is 3.
    println!(
        "\n| estimator | position RMSE (cm), mean ± sd over {} flights | median | orientation RMSE (°) | ATE (cm) | mean position NEES (consistent: 3; one sample's 95 % interval 0.216–9.35) | wall µs / update (this build) | thread CPU µs / update (stage set-up included) |",
        seeds.len()
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (kind, runs) in kinds.iter().zip(&table) {
        let v: Vec<f64> = runs.iter().map(|r| r.rmse_cm).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64)
            .sqrt();
        let mut s = v.clone();
        s.sort_by(f64::total_cmp);
        let med = s[s.len() / 2];
        let avg = |f: fn(&Run) -> f64| runs.iter().map(f).sum::<f64>() / runs.len() as f64;
        println!(
            "| {} | {mean:.2} ± {sd:.2} | {med:.2} | {:.3} | {:.2} | {:.2} | {:.1} | {:.1} |",
            kind.label(),
            avg(|r| r.rot_deg),
            avg(|r| r.ate_cm),
            avg(|r| r.nees),
            avg(|r| r.us_per_update),
            avg(|r| r.cpu_us_per_update),
        );
    }
}
