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
//! Then SLAM mode, on a moving camera: [`vio_frame::sway_frames`], a camera swaying 0.4 m
//! sideways (4 s period) in front of 50 fixed landmarks, each tracked under its own slot for
//! the whole run and immature in the shared map (`mature: false`), so that the tracks gain
//! parallax and the MSCKF triangulates and uses them — a hovering camera never does (its
//! tracks have no baseline), which made this block time bookkeeping only before. Timed: the
//! MSCKF-EKF baseline, the PF whose pose step is the shared MSCKF part (`SlamParams::msckf`,
//! the SLAM default) and the FastSLAM 2.0 pose step (`msckf: false`, each particle's own
//! landmark filters; `weigh_relative_sigma` raised to 10 so that every observation is
//! linearised, weighed, enters the pose step and updates its landmark). Printed with each: the
//! features the MSCKF used per frame and the position error at the end (these frames are
//! odometry: nothing bounds the drift).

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
use evstream::estimate::vio::{MatchedObservation, VioFilter};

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

/// [`time_filter`] on the sway frames, cycled; also returns the position error against the
/// sway's true position at the end.
fn time_sway<F: VioFilter>(
    f: &mut F,
    start: &NavState,
    frames: &[vio_frame::SwayFrame],
    iters: u32,
) -> (f64, f64, f64) {
    let mut k = 0usize;
    let mut obs = Vec::with_capacity(frames.iter().map(|f| f.obs.len()).max().unwrap_or(0));
    let mut step = |f: &mut F| {
        let frame = &frames[k % frames.len()];
        // Each cycle's tracks are new landmarks: serials go on (a copy of ≈ 50 observations,
        // about 1 µs, inside the timing).
        let cycle = (k / frames.len()) as u32 * vio_frame::SWAY_SERIALS_PER_PERIOD;
        obs.clear();
        obs.extend(frame.obs.iter().map(|o| {
            let mut o = *o;
            if let Some(s) = o.slot.as_mut() {
                s.serial += cycle;
            }
            o
        }));
        for a in &frame.accel {
            f.propagate(a, &Vector3::zeros(), 0.005);
        }
        f.update(&obs, 0.01);
        k += 1;
    };
    for _ in 0..iters / 10 {
        step(f);
    }
    let wall = std::time::Instant::now();
    let c0 = common::thread_cpu_ns();
    for _ in 0..iters {
        step(f);
    }
    let c1 = common::thread_cpu_ns();
    let w = wall.elapsed().as_secs_f64() * 1e6 / f64::from(iters);
    let n = iters / 10 + iters;
    let truth = vio_frame::sway_position(start, n as usize);
    let off = (f.estimate().0.p - truth).norm();
    ((c1 - c0) / 1e3 / f64::from(iters), w, off)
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
    let frames = vio_frame::sway_frames(&state, 50, 7);
    let start = vio_frame::sway_start(&state);
    let in_view: usize = frames.iter().map(|f| f.obs.len()).sum();
    println!(
        "SLAM mode, a swaying camera ({:.1} of 50 landmarks tracked per frame, one track ending per frame):",
        in_view as f64 / frames.len() as f64
    );
    let mut msckf = Msckf::new(MsckfParams::default(), PinholeCamera::DVS240).unwrap();
    msckf.reset(&start);
    let (m_cpu, m_wall, m_off) = time_sway(&mut msckf, &start, &frames, iters);
    let used = msckf.stats().features as f64 / f64::from(iters + iters / 10);
    println!(
        "MSCKF-EKF          cpu {m_cpu:8.2} µs  wall {m_wall:8.2} µs  ({used:.1} features used per frame, {:.1} cm off at the end)",
        m_off * 100.0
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
        pf.reset(&start);
        let (cpu, wall, off) = time_sway(&mut pf, &start, &frames, iters);
        let maps = pf.particle_maps().unwrap();
        println!(
            "PF N={n:<3} {} cpu {cpu:8.2} µs  wall {wall:8.2} µs  ({:.1}× the EKF's CPU time; {:.1} cm off at the end; {} resamplings, {} chunk copies, {} chunks in use)",
            if with_msckf {
                "MSCKF part   "
            } else {
                "FastSLAM 2.0 "
            },
            cpu / ekf_cpu,
            off * 100.0,
            pf.stats().resamples,
            maps.store.copies(),
            maps.store.chunks_in_use()
        );
    }
}
