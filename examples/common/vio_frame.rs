//! The frame that `benches/pf.rs` and `examples/pf_cpu_time.rs` time a filter update on
//! (included by both with `#[path]`).

use nalgebra::{Matrix3, Rotation3, Vector3};

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::imu::NavState;
use evstream::estimate::vio::MatchedObservation;
use evstream::rng::SeededRng;

/// 50 landmarks 2–6 m in front of a camera at `state`, observed with 0.5 px noise and 1 %
/// outliers, spread over the image, with the small intra-frame motion of an asynchronous
/// tracker.
pub fn observations(state: &NavState, m: usize, seed: u64) -> Vec<MatchedObservation> {
    let cam = PinholeCamera::DVS240;
    let mut rng = SeededRng::new(seed);
    let r = state.q.to_rotation_matrix().into_inner();
    (0..m)
        .map(|k| {
            let pc = Vector3::new((rng.unit() - 0.5) * 2.4, (rng.unit() - 0.5) * 1.8, 1.0)
                * (2.0 + 4.0 * rng.unit());
            let world = r * pc + state.p;
            let noise = if k % 100 == 0 { 8.0 } else { 0.5 };
            let (u, v) = (
                pc.x / pc.z + rng.normal() * noise / cam.fx,
                pc.y / pc.z + rng.normal() * noise / cam.fy,
            );
            MatchedObservation {
                uv: (u, v),
                px: (cam.fx * u + cam.cx, cam.fy * v + cam.cy),
                world,
                world_cov: Matrix3::identity() * 1e-4,
                rel_r: Rotation3::new(Vector3::new(0.0, 0.0, 1e-4 * rng.unit())).into_inner(),
                rel_p: Vector3::new(1e-3 * rng.unit(), 0.0, 0.0),
                slot: None,
                mature: true,
            }
        })
        .collect()
}

/// One 10 ms frame of [`sway_frames`]: the two 5 ms IMU readings before it (body-frame
/// specific force; the gyro reads zero, the attitude is constant) and the observations at its
/// end.
#[allow(dead_code)] // `benches/pf.rs` includes this file for `observations` only.
pub struct SwayFrame {
    /// Specific force over the two IMU steps, m/s².
    pub accel: [Vector3<f64>; 2],
    /// The tracked landmarks at the frame's end (see [`sway_frames`] for the slots' serials).
    pub obs: Vec<MatchedObservation>,
}

/// Sway amplitude along the camera's x axis, m.
const SWAY_AMPLITUDE: f64 = 0.4;
/// Sway period, s (400 frames).
const SWAY_PERIOD: f64 = 4.0;
/// Frames a track lives, the last one unobserved (the track is lost there).
pub const SWAY_TRACK_FRAMES: usize = 50;
/// Track generations per sway period (400 / 50): the serials [`sway_frames`] gives repeat
/// with this period, so a caller cycling the frames adds this much per cycle.
pub const SWAY_SERIALS_PER_PERIOD: u32 = 8;

/// The state at the start of [`sway_frames`]: `state` moving at the sway's peak speed.
#[allow(dead_code)]
pub fn sway_start(state: &NavState) -> NavState {
    let omega = core::f64::consts::TAU / SWAY_PERIOD;
    NavState {
        v: state.q * Vector3::x() * (SWAY_AMPLITUDE * omega),
        ..*state
    }
}

/// The true position after `frames` frames of [`sway_frames`] (cycled) from `state`'s centre.
#[allow(dead_code)]
pub fn sway_position(state: &NavState, frames: usize) -> Vector3<f64> {
    let omega = core::f64::consts::TAU / SWAY_PERIOD;
    let t = frames as f64 * 0.01;
    state.p + state.q * Vector3::x() * (SWAY_AMPLITUDE * (omega * t).sin())
}

/// One period of a camera swaying sideways in front of `m` fixed landmarks — `A sin ωt` along
/// its own x axis, A = 0.4 m, period 4 s, 10 ms frames — so that tracks gain parallax and the
/// MSCKF triangulates them (a hovering camera's tracks have no baseline and never do).
/// The landmarks are 2–6 m deep, spread over the image with room for the sway: every one is in
/// view in every frame (0.5 px noise, every 100th at 8 px). The track of landmark `k` lives
/// [`SWAY_TRACK_FRAMES`] frames (0.5 s, about 16 clones of the default MSCKF window, so it is
/// used when lost), is not observed in its last frame and starts again under the next serial
/// of slot `k`; the tracks are staggered, so one ends in every frame (with `m` = 50). Serials
/// run `0..SWAY_SERIALS_PER_PERIOD` over the period, which is seamless, so the frames can be
/// cycled for as long as a timing needs.
#[allow(dead_code)]
pub fn sway_frames(state: &NavState, m: usize, seed: u64) -> Vec<SwayFrame> {
    use evstream::estimate::imu::gravity_world;
    use evstream::estimate::vio::LandmarkSlot;
    let cam = PinholeCamera::DVS240;
    let mut rng = SeededRng::new(seed);
    let r = state.q.to_rotation_matrix().into_inner();
    let axis = r * Vector3::x();
    // Half the image in normalised coordinates, less a 4 px margin.
    let (hx, hy) = (
        (f64::from(cam.width) / 2.0 - 4.0) / cam.fx,
        (f64::from(cam.height) / 2.0 - 4.0) / cam.fy,
    );
    let world: Vec<Vector3<f64>> = (0..m)
        .map(|_| {
            let z = 2.0 + 4.0 * rng.unit();
            // x within the image at both ends of the sway.
            let x = (rng.unit() - 0.5) * 2.0 * (hx * z - SWAY_AMPLITUDE);
            let y = (rng.unit() - 0.5) * 2.0 * hy * z;
            r * Vector3::new(x, y, z) + state.p
        })
        .collect();
    let omega = core::f64::consts::TAU / SWAY_PERIOD;
    let frames = (SWAY_PERIOD / 0.01).round() as usize;
    // Specific force in the body frame at time t: Rᵀ (a(t) − g).
    let force = |t: f64| {
        let a = axis * (-SWAY_AMPLITUDE * omega * omega * (omega * t).sin());
        r.transpose() * (a - gravity_world())
    };
    (1..=frames)
        .map(|f| {
            let t = f as f64 * 0.01;
            // Each 5 ms reading at its step's midpoint.
            let accel = [force(t - 0.0075), force(t - 0.0025)];
            let p = state.p + axis * (SWAY_AMPLITUDE * (omega * t).sin());
            let obs = world
                .iter()
                .enumerate()
                .filter_map(|(k, w)| {
                    let age = (f + k) % SWAY_TRACK_FRAMES;
                    let serial = ((f + k) / SWAY_TRACK_FRAMES) as u32 % SWAY_SERIALS_PER_PERIOD;
                    let pc = r.transpose() * (w - p);
                    let noise = if k % 100 == 0 { 8.0 } else { 0.5 };
                    let (u, v) = (
                        pc.x / pc.z + rng.normal() * noise / cam.fx,
                        pc.y / pc.z + rng.normal() * noise / cam.fy,
                    );
                    (age != 0).then_some(MatchedObservation {
                        uv: (u, v),
                        px: (cam.fx * u + cam.cx, cam.fy * v + cam.cy),
                        world: *w,
                        world_cov: Matrix3::identity() * 1e-4,
                        rel_r: Matrix3::identity(),
                        rel_p: Vector3::zeros(),
                        slot: Some(LandmarkSlot {
                            index: k as u32,
                            serial,
                        }),
                        mature: false,
                    })
                })
                .collect();
            SwayFrame { accel, obs }
        })
        .collect()
}
