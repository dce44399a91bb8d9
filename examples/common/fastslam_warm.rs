//! The warmed-up FastSLAM filter that `benches/fastslam.rs` and `examples/fastslam_cpu_time.rs`
//! both time (included by path: benches cannot share a module otherwise).

use evstream::estimate::fastslam::{Algorithm, FastSlam};
use evstream::sim::planar::PlanarLog;

/// A filter stepped through `log` until its first particle has mapped every landmark, and the
/// number of steps that took (so the timed steps all update a full map).
pub fn warm(log: &PlanarLog, algo: Algorithm, particles: usize) -> (FastSlam, usize) {
    let mut f = FastSlam::new(log.filter_params(algo, particles), log.initial_pose, 1).unwrap();
    for (k, s) in log.steps.iter().enumerate() {
        f.step(&s.ud, log.dt, &s.z);
        if f.particles()[0].map.len() == log.landmarks.len() {
            return (f, k + 1);
        }
    }
    panic!("not every landmark was seen");
}
