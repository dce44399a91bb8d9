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
