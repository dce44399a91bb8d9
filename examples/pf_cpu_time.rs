//! CPU time per measurement update of the particle filter (N = 16, 32, 64, 128, 50 matched
//! features) and of the EKF on the same observations — the set-up of `benches/pf.rs`
//! (`vio_update_50_features`), timed by the thread's own CPU time
//! (`examples/common`: `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`) instead of wall time, so that
//! other work on a shared machine does not count (cache and memory-bandwidth contention still
//! does); the criterion bench is the reference on an idle machine.
//!
//! ```text
//! cargo run --release --example pf_cpu_time [-- ITERATIONS]
//! ```
//!
//! Then the same frames in SLAM mode: every observation carries a landmark slot, each
//! particle keeps its own landmark filters (`pf::slam`, FastSLAM 2.0 path) and is weighed on
//! them. With a hovering camera the landmarks never gain parallax, so the weighing threshold
//! `weigh_relative_sigma` is raised to 10 for this timing: every observation is linearised,
//! weighed, enters the pose step and updates its landmark — the full per-update cost.
//!
//! The SLAM observations are immature in the shared map (`mature: false`), so that the
//! default pose step — the shared MSCKF part (`SlamParams::msckf`) — clones every third frame
//! and uses the tracks' multi-state constraints (here a track is used when it fills the
//! 30-clone window: all 50 every 90 frames); the FastSLAM 2.0 pose step (`msckf: false`) and
//! the MSCKF-EKF baseline alone are timed on the same frames.

mod common;
#[path = "common/vio_frame.rs"]
mod vio_frame;

use nalgebra::Vector3;

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::ekf::msckf::{Msckf, MsckfParams};
use evstream::estimate::ekf::{EkfParams, Eskf};
use evstream::estimate::imu::{NavState, gravity_world};
use evstream::estimate::pf::slam::SlamParams;
use evstream::estimate::pf::{ParticleFilter, PfParams};
use evstream::estimate::vio::{LandmarkSlot, MatchedObservation, VioFilter};

fn time_filter<F: VioFilter>(
    f: &mut F,
    hover: &Vector3<f64>,
    obs: &[MatchedObservation],
    iters: u32,
) -> (f64, f64) {
    // Warm-up, then the timed frames.
    for _ in 0..iters / 10 {
        f.propagate(hover, &Vector3::zeros(), 0.005);
        f.propagate(hover, &Vector3::zeros(), 0.005);
        f.update(obs, 0.01);
    }
    let wall = std::time::Instant::now();
    let c0 = common::thread_cpu_ns();
    for _ in 0..iters {
        f.propagate(hover, &Vector3::zeros(), 0.005);
        f.propagate(hover, &Vector3::zeros(), 0.005);
        f.update(obs, 0.01);
    }
    let c1 = common::thread_cpu_ns();
    let w = wall.elapsed().as_secs_f64() * 1e6 / f64::from(iters);
    ((c1 - c0) / 1e3 / f64::from(iters), w)
}

fn main() {
    let iters: u32 = std::env::args()
        .nth(1)
        .map_or(20_000, |s| s.parse().expect("ITERATIONS"));
    let state = NavState {
        p: Vector3::new(5.0, 5.0, 1.5),
        v: Vector3::zeros(),
        q: nalgebra::UnitQuaternion::from_euler_angles(-1.5, 0.1, 0.3),
        ..NavState::default()
    };
    let hover = -(state.q.inverse() * gravity_world());
    let obs = vio_frame::observations(&state, 50, 7);
    println!("{iters} frames each (2 IMU steps + 1 update with 50 features); µs per frame");
    let mut ekf = Eskf::new(EkfParams::default(), PinholeCamera::DVS240).unwrap();
    ekf.reset(&state);
    let (ekf_cpu, ekf_wall) = time_filter(&mut ekf, &hover, &obs, iters);
    println!("EKF      cpu {ekf_cpu:8.2} µs  wall {ekf_wall:8.2} µs");
    for n in [16usize, 32, 64, 128] {
        let mut pf = ParticleFilter::new(
            PfParams {
                particles: n,
                ..PfParams::default()
            },
            PinholeCamera::DVS240,
        )
        .unwrap();
        pf.reset(&state);
        let (cpu, wall) = time_filter(&mut pf, &hover, &obs, iters);
        let off = (pf.estimate().0.p - state.p).norm();
        assert!(off < 0.05, "PF{n} drifted {off} m off the observed pose");
        println!(
            "PF N={n:<3} cpu {cpu:8.2} µs  wall {wall:8.2} µs  ({:.1}× the EKF's CPU time)",
            cpu / ekf_cpu
        );
    }
    let slam_obs: Vec<MatchedObservation> = obs
        .iter()
        .enumerate()
        .map(|(k, o)| MatchedObservation {
            slot: Some(LandmarkSlot {
                index: k as u32,
                serial: 0,
            }),
            mature: false,
            ..*o
        })
        .collect();
    let mut msckf = Msckf::new(MsckfParams::default(), PinholeCamera::DVS240).unwrap();
    msckf.reset(&state);
    let (m_cpu, m_wall) = time_filter(&mut msckf, &hover, &slam_obs, iters);
    println!(
        "SLAM mode, immature landmarks: MSCKF-EKF cpu {m_cpu:8.2} µs  wall {m_wall:8.2} µs ({} features used)",
        msckf.stats().features
    );
    println!("PF with per-particle landmark maps, 50 landmarks each:");
    for (n, with_msckf) in [16usize, 32, 64, 128]
        .into_iter()
        .map(|n| (n, true))
        .chain([16usize, 32, 64, 128].into_iter().map(|n| (n, false)))
    {
        let mut pf = ParticleFilter::new(
            PfParams {
                particles: n,
                slam: SlamParams {
                    weigh_relative_sigma: 10.0,
                    msckf: with_msckf,
                    ..SlamParams::default()
                },
                ..PfParams::default()
            },
            PinholeCamera::DVS240,
        )
        .unwrap();
        pf.reset(&state);
        let (cpu, wall) = time_filter(&mut pf, &hover, &slam_obs, iters);
        let maps = pf.particle_maps().unwrap();
        println!(
            "PF N={n:<3} {} cpu {cpu:8.2} µs  wall {wall:8.2} µs  ({:.1}× the EKF's CPU time; {} resamplings, {} chunk copies, {} chunks in use)",
            if with_msckf {
                "MSCKF part   "
            } else {
                "FastSLAM 2.0 "
            },
            cpu / ekf_cpu,
            pf.stats().resamples,
            maps.store.copies(),
            maps.store.chunks_in_use()
        );
    }
}
