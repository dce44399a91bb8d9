//! The whole chain of paper 000 on a short simulated flight: DVS events → FA-Harris → tracker
//! (`estimate::events`) → the VIO front end → PF and EKF poses. The flight is short (the event
//! simulation is slow in a debug build), too short for SLAM landmarks to mature, so the map is
//! the known one (localisation mode): every track must find its landmark by re-identification.

use evstream::estimate::ekf::{EkfParams, ekf_stage};
use evstream::estimate::events::{EventTrackerParams, tracks_from_events};
use evstream::estimate::pf::{PfParams, pf_stage};
use evstream::estimate::track::merge_inputs;
use evstream::estimate::vio::{PoseEstimate, VioParams};
use evstream::event::{SensorSize, TimeDelta};
use evstream::metrics::trajectory3d as metrics;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::Stage;

#[test]
fn events_become_tracks_on_true_corners_and_the_estimators_use_them() {
    let flight = Flight::generate(&FlightConfig {
        duration: TimeDelta::from_millis(300),
        ..FlightConfig::new(3)
    });
    let events = flight.events();
    let tracks = tracks_from_events(
        &events,
        SensorSize::DAVIS240,
        &EventTrackerParams::default(),
    )
    .unwrap();
    assert!(tracks.len() > 300, "{} track updates", tracks.len());
    assert!(tracks.windows(2).all(|w| w[0].t <= w[1].t));
    // The tracked corners are the warehouse's checker corners: most updates lie within 3 px of
    // the true projection of one.
    let cam = flight.config.camera;
    let near = tracks
        .iter()
        .filter(|u| {
            let s = u.t.0 as f64 * 1e-6;
            let (o, rt) = (
                flight.trajectory.position(s, 0),
                flight.trajectory.rotation(s).inverse(),
            );
            flight.warehouse.landmarks.iter().any(|l| {
                cam.project(&(rt * (l.position - o)))
                    .is_some_and(|(x, y)| (x - u.x).powi(2) + (y - u.y).powi(2) <= 9.0)
            })
        })
        .count();
    assert!(
        near * 10 > tracks.len() * 8,
        "{near} of {} updates near a true corner",
        tracks.len()
    );
    let inputs = merge_inputs(&flight.imu, &tracks);
    let (init, t0) = (flight.initial_state(), flight.imu[0].t);
    let pf = PfParams {
        particles: 16,
        seed: 2,
        ..PfParams::default()
    };
    let mut pf = pf_stage(pf, VioParams::default(), cam, init, t0).unwrap();
    let mut ekf = ekf_stage(EkfParams::default(), VioParams::default(), cam, init, t0).unwrap();
    for l in &flight.warehouse.landmarks {
        pf.map_mut().insert_known(l.position, 0.002);
        ekf.map_mut().insert_known(l.position, 0.002);
    }
    let mut runs: Vec<(Vec<PoseEstimate>, u64)> = Vec::new();
    let mut out = Vec::new();
    pf.process(&inputs, &mut out);
    pf.flush(&mut out);
    runs.push((out, pf.vio_stats().updates));
    let mut out = Vec::new();
    ekf.process(&inputs, &mut out);
    ekf.flush(&mut out);
    runs.push((out, ekf.vio_stats().updates));
    for (poses, updates) in &runs {
        // A pose at least every 10 ms, and measurement updates with landmarks bound to the
        // event tracks.
        assert!(poses.len() >= 28, "{} poses", poses.len());
        assert!(*updates > 0, "no update used a landmark");
        assert!(poses.iter().any(|p| p.observations > 0));
        let pairs: Vec<_> = poses
            .iter()
            .map(|e| (e.pose(), flight.pose_at(e.t)))
            .collect();
        let rmse = metrics::position_rmse(&pairs);
        assert!(rmse.is_finite() && rmse < 0.05, "position RMSE {rmse} m");
    }
}
