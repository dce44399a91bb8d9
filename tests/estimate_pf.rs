//! The particle filter and its baselines: unbiased resampling, determinism for a seed, the
//! stage contract, localisation against a known map, and the SLAM front end on simulated
//! flights (short ones: the full evaluation is `examples/vio_eval.rs`).

use evstream::estimate::ekf::{EkfParams, ekf_stage};
use evstream::estimate::pf::resample::{Resampling, resample};
use evstream::estimate::pf::{PfParams, imu_only_pf_stage, pf_stage};
use evstream::estimate::track::{VioInput, merge_inputs};
use evstream::estimate::vio::{PoseEstimate, VioParams};
use evstream::event::{Pose, TimeDelta};
use evstream::metrics::trajectory3d as metrics;
use evstream::rng::SeededRng;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::run_to_end;
use evstream::testing::StageHarness;

const SCHEMES: [Resampling; 4] = [
    Resampling::Systematic,
    Resampling::Stratified,
    Resampling::Residual,
    Resampling::Multinomial,
];

/// Mean copies of each particle over `reps` resamplings.
fn mean_copies(
    weights: &[f64],
    reps: usize,
    mut draw: impl FnMut(&mut SeededRng, &mut [usize]),
) -> Vec<f64> {
    let n = weights.len();
    let mut rng = SeededRng::new(42);
    let mut out = vec![0usize; n];
    let mut counts = vec![0u64; n];
    for _ in 0..reps {
        draw(&mut rng, &mut out);
        for &i in &out {
            counts[i] += 1;
        }
    }
    counts.iter().map(|&c| c as f64 / reps as f64).collect()
}

/// Every mean copy count within 5 standard errors of `N · w_i`, using the multinomial variance
/// `N w (1 − w)` (the largest of the four schemes') as the bound.
fn unbiased(weights: &[f64], copies: &[f64], reps: usize) -> Result<(), String> {
    let n = weights.len() as f64;
    for (i, (&w, &c)) in weights.iter().zip(copies).enumerate() {
        let expected = n * w;
        let se = (n * w * (1.0 - w) / reps as f64).sqrt().max(1e-3);
        if (c - expected).abs() > 5.0 * se {
            return Err(format!(
                "particle {i}: {c:.4} copies on average, expected {expected:.4} (±{:.4})",
                5.0 * se
            ));
        }
    }
    Ok(())
}

fn test_weights() -> Vec<f64> {
    // Particles with N·w > 1 (several copies), fractional ones, and a zero.
    let raw = [5.0, 0.3, 2.2, 0.0, 1.0, 0.05, 3.7, 0.75, 1.5, 0.5];
    let s: f64 = raw.iter().sum();
    raw.iter().map(|w| w / s).collect()
}

#[test]
fn every_resampling_scheme_is_unbiased() {
    let w = test_weights();
    let reps = 40_000;
    let mut scratch = vec![0.0; w.len()];
    for scheme in SCHEMES {
        let copies = mean_copies(&w, reps, |rng, out| {
            resample(scheme, &w, rng, out, &mut scratch)
        });
        unbiased(&w, &copies, reps).unwrap_or_else(|e| panic!("{scheme:?}: {e}"));
    }
}

#[test]
fn the_check_catches_the_residual_resampling_bug_of_a_well_known_python_library() {
    // The copy counts subtracted from w instead of from N·w, then the (partly negative)
    // residuals normalised and drawn from: light particles are drawn too often.
    let w = test_weights();
    let n = w.len();
    let reps = 40_000;
    let copies = mean_copies(&w, reps, |rng, out| {
        let floors: Vec<usize> = w.iter().map(|x| (n as f64 * x).floor() as usize).collect();
        let mut k = 0;
        for (i, &c) in floors.iter().enumerate() {
            for _ in 0..c {
                out[k] = i;
                k += 1;
            }
        }
        let residual: Vec<f64> = w.iter().zip(&floors).map(|(x, &c)| x - c as f64).collect();
        let total: f64 = residual.iter().sum();
        let mut cum = 0.0;
        let cdf: Vec<f64> = residual
            .iter()
            .map(|r| {
                cum += r / total;
                cum
            })
            .collect();
        for slot in &mut out[k..] {
            let u = rng.unit();
            *slot = cdf.iter().position(|&c| u < c).unwrap_or(n - 1);
        }
    });
    assert!(unbiased(&w, &copies, reps).is_err(), "{copies:?}");
}

fn short_flight(seed: u64, secs: f64) -> Flight {
    Flight::generate(&FlightConfig {
        duration: TimeDelta::from_secs_f64(secs).unwrap(),
        ..FlightConfig::new(seed)
    })
}

fn pf_run(flight: &Flight, params: PfParams, inputs: &[VioInput]) -> Vec<PoseEstimate> {
    let mut s = pf_stage(
        params,
        VioParams::default(),
        flight.config.camera,
        flight.initial_state(),
        flight.imu[0].t,
    )
    .unwrap();
    run_to_end(&mut s, inputs)
}

#[test]
fn the_particle_filter_is_deterministic_for_a_seed() {
    let flight = short_flight(21, 1.5);
    let inputs = merge_inputs(&flight.imu, &flight.tracks);
    let params = PfParams {
        particles: 32,
        seed: 5,
        ..PfParams::default()
    };
    let a = pf_run(&flight, params, &inputs);
    let b = pf_run(&flight, params, &inputs);
    assert!(!a.is_empty());
    assert_eq!(a, b);
    let c = pf_run(&flight, PfParams { seed: 6, ..params }, &inputs);
    assert_ne!(a, c, "another seed, other particles");
}

#[test]
fn pf_and_ekf_stages_keep_the_stage_contract() {
    let flight = short_flight(22, 0.4);
    let inputs = merge_inputs(&flight.imu, &flight.tracks);
    let cam = flight.config.camera;
    let init = flight.initial_state();
    let t0 = flight.imu[0].t;
    StageHarness::new(|| {
        pf_stage(
            PfParams {
                particles: 16,
                ..PfParams::default()
            },
            VioParams::default(),
            cam,
            init,
            t0,
        )
        .unwrap()
    })
    .cases(6)
    .check(&inputs);
    StageHarness::new(|| {
        ekf_stage(EkfParams::default(), VioParams::default(), cam, init, t0).unwrap()
    })
    .cases(6)
    .check(&inputs);
}

fn rmse(flight: &Flight, out: &[PoseEstimate]) -> f64 {
    let pairs: Vec<(Pose, Pose)> = out
        .iter()
        .map(|e| (e.pose(), flight.pose_at(e.t)))
        .collect();
    metrics::position_rmse(&pairs)
}

#[test]
fn localisation_against_a_known_map_beats_dead_reckoning() {
    let flight = short_flight(23, 4.0);
    let inputs = merge_inputs(&flight.imu, &flight.tracks);
    let cam = flight.config.camera;
    let init = flight.initial_state();
    let t0 = flight.imu[0].t;
    let known = |map: &mut evstream::estimate::map::LandmarkMap| {
        for l in &flight.warehouse.landmarks {
            map.insert_known(l.position, 0.002).unwrap();
        }
    };
    let mut ekf = ekf_stage(EkfParams::default(), VioParams::default(), cam, init, t0).unwrap();
    known(ekf.map_mut());
    let ekf_out = run_to_end(&mut ekf, &inputs);
    let mut pf = pf_stage(PfParams::default(), VioParams::default(), cam, init, t0).unwrap();
    known(pf.map_mut());
    let pf_out = run_to_end(&mut pf, &inputs);
    let mut imu =
        imu_only_pf_stage(PfParams::default(), VioParams::default(), cam, init, t0).unwrap();
    let imu_out = run_to_end(&mut imu, &inputs);
    let (e, p, i) = (
        rmse(&flight, &ekf_out),
        rmse(&flight, &pf_out),
        rmse(&flight, &imu_out),
    );
    assert!(
        ekf.map().stats().reidentified > 50,
        "{:?}",
        ekf.map().stats()
    );
    assert!(e < 0.02, "EKF against the known map: {e} m");
    assert!(p < 0.05, "PF against the known map: {p} m");
    assert!(p < 0.1 * i, "PF {p} m vs IMU only {i} m");
}

#[test]
fn slam_builds_a_map_and_tracks_the_pose_on_a_short_flight() {
    let flight = short_flight(24, 3.0);
    let inputs = merge_inputs(&flight.imu, &flight.tracks);
    let cam = flight.config.camera;
    let mut ekf = ekf_stage(
        EkfParams::default(),
        VioParams::default(),
        cam,
        flight.initial_state(),
        flight.imu[0].t,
    )
    .unwrap();
    let out = run_to_end(&mut ekf, &inputs);
    let map = ekf.map();
    assert!(map.mature() > 30, "{} mature landmarks", map.mature());
    // Mature landmarks lie on the warehouse's corners (within the map's own drift).
    let near = map
        .landmarks()
        .filter(|l| l.mature)
        .filter(|l| {
            flight
                .warehouse
                .landmarks
                .iter()
                .any(|g| (g.position - l.world).norm() < 0.15)
        })
        .count();
    assert!(near * 10 >= map.mature() * 8, "{near} of {}", map.mature());
    let e = rmse(&flight, &out);
    assert!(e < 0.15, "{e} m over 3 s");
    assert!(ekf.vio_stats().updates > 200);
}

/// A camera accelerating back and forth past a static scene of 40 points (constant velocity
/// would leave the scale unobservable), exact IMU and
/// 0.3 px observations keyed by landmark slot: the per-particle maps must converge to the
/// points, the pose must stay on the true trajectory, and resampling must share storage —
/// on the FastSLAM 2.0 pose step (`msckf: false`), where the landmarks weigh and correct.
#[test]
fn per_particle_maps_converge_on_a_static_scene_and_share_storage() {
    for (particles, pose_tol) in [(1usize, 0.02), (32, 0.08)] {
        static_scene(particles, pose_tol, false);
    }
}

/// The same scene with the default pose step (the shared MSCKF part, per-particle landmarks
/// neither weighing nor maintained): the multi-state constraints are used and keep the pose
/// on the trajectory (dead reckoning alone is exact here, so the check is that the
/// constraints and the roughening do not pull it off).
#[test]
fn the_msckf_pose_step_tracks_the_static_scene() {
    static_scene(8, 0.02, true);
}

/// The covariance the PF reports on the shared MSCKF path: not weighed (the default), the
/// Gaussian part's pose covariance exactly (the particles' roughening spread is not
/// uncertainty of the estimate); weighed, the mixture's, that plus the particles' weighted
/// spread about the mean.
#[test]
fn the_msckf_pose_step_reports_the_gaussian_or_the_mixture_covariance() {
    use evstream::estimate::vio::VioFilter;
    for weigh_mature in [false, true] {
        let (pf, _, _) = static_scene_filter(8, true, weigh_mature);
        let (mean, cov) = pf.estimate();
        let gaussian = pf.particle_maps().unwrap().msckf().unwrap().estimate().1;
        if !weigh_mature {
            assert_eq!(cov, gaussian);
            continue;
        }
        let mut spread = nalgebra::Matrix6::<f64>::zeros();
        for (x, w) in pf.particles().iter().zip(pf.weights()) {
            let dp = x.p - mean.p;
            let d = mean.q.inverse() * x.q;
            let sign = if d.w < 0.0 { -2.0 } else { 2.0 };
            let dth = nalgebra::Vector3::new(d.i, d.j, d.k) * sign;
            let d = nalgebra::Vector6::new(dp.x, dp.y, dp.z, dth.x, dth.y, dth.z);
            spread += d * d.transpose() * *w;
        }
        assert!(spread.trace() > 0.0, "the weighed particles differ");
        let diff = (cov - gaussian - spread).abs().max();
        assert!(diff <= 1e-9 * spread.abs().max(), "{diff} {spread}");
    }
}

fn static_scene(particles: usize, pose_tol: f64, msckf: bool) {
    use evstream::estimate::pf::slam::CHUNK;
    use evstream::estimate::vio::VioFilter;
    let (pf, points, truth) = static_scene_filter(particles, msckf, false);
    let (est, _) = pf.estimate();
    let err = (est.p - truth).norm();
    eprintln!("N={particles} pose error {err}");
    assert!(err < pose_tol, "N={particles}: {:?} vs {truth:?}", est.p);
    if msckf {
        let ms = pf.particle_maps().unwrap().msckf().unwrap();
        assert!(ms.stats().features > 20, "{:?}", ms.stats());
        return;
    }
    let maps = pf.particle_maps().unwrap();
    let w = pf.weights();
    let best = (0..w.len()).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap();
    let mut converged = 0;
    let mut close = 0;
    for (i, x) in points.iter().enumerate() {
        let l = maps.store.get(best, i);
        if l.valid && l.relative_sigma() < 0.05 {
            converged += 1;
            if (l.world() - x).norm() < 0.1 {
                close += 1;
            }
        }
    }
    eprintln!("N={particles}: {close} of {converged} within 10 cm");
    assert!(converged >= 20, "{converged} converged");
    assert!(
        close * 10 >= converged * 8,
        "{close} of {converged} within 10 cm"
    );
    // Copy-on-write: after resampling the particles share most chunks.
    let total = w.len() * maps.store.slots() / CHUNK;
    eprintln!(
        "N={particles}: {} of {total} chunks",
        maps.store.chunks_in_use()
    );
    if particles > 1 {
        assert!(pf.stats().resamples > 0);
        assert!(
            maps.store.chunks_in_use() * 2 < total,
            "{} of {total}",
            maps.store.chunks_in_use()
        );
    }
}

/// The static scene's filter after 2 s: `(filter, points, true final position)`.
fn static_scene_filter(
    particles: usize,
    msckf: bool,
    weigh_mature: bool,
) -> (
    evstream::estimate::pf::ParticleFilter,
    Vec<nalgebra::Vector3<f64>>,
    nalgebra::Vector3<f64>,
) {
    use evstream::estimate::camera::PinholeCamera;
    use evstream::estimate::imu::{NavState, gravity_world};
    use evstream::estimate::pf::ParticleFilter;
    use evstream::estimate::pf::slam::SlamParams;
    use evstream::estimate::vio::{LandmarkSlot, MatchedObservation, VioFilter};
    use nalgebra::{Matrix3, UnitQuaternion, Vector3};
    let cam = PinholeCamera::DVS240;
    let mut rng = SeededRng::new(3);
    // Camera looking along world +y (z forward), oscillating: p(t) = Σ a_k sin(ω_k t).
    let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
    let q = UnitQuaternion::from_matrix(&r);
    let amp = Vector3::new(0.4, 0.1, 0.2);
    let om = Vector3::new(3.0, 4.0, 2.2);
    let pos = |t: f64| {
        Vector3::new(
            amp.x * (om.x * t).sin(),
            amp.y * (om.y * t).sin(),
            amp.z * (om.z * t).sin(),
        )
    };
    let vel = |t: f64| {
        Vector3::new(
            amp.x * om.x * (om.x * t).cos(),
            amp.y * om.y * (om.y * t).cos(),
            amp.z * om.z * (om.z * t).cos(),
        )
    };
    let acc = |t: f64| -pos(t).component_mul(&om.component_mul(&om));
    let v = vel(0.0);
    let points: Vec<Vector3<f64>> = (0..40)
        .map(|_| {
            Vector3::new(
                rng.unit() * 4.0 - 1.0,
                3.0 + rng.unit() * 3.0,
                rng.unit() * 2.0 - 1.0,
            )
        })
        .collect();
    let start = NavState {
        p: Vector3::zeros(),
        v,
        q,
        ..NavState::default()
    };
    let mut pf = ParticleFilter::new(
        PfParams {
            particles,
            slam: SlamParams {
                msckf,
                weigh_mature,
                ..SlamParams::default()
            },
            ..PfParams::default()
        },
        cam,
    )
    .unwrap();
    pf.reset(&start);
    let f = |t: f64| q.inverse() * (acc(t) - gravity_world());
    let mut obs = Vec::new();
    for k in 1..=200 {
        let t = 0.01 * f64::from(k);
        pf.propagate(&f(t - 0.0075), &Vector3::zeros(), 0.005);
        pf.propagate(&f(t - 0.0025), &Vector3::zeros(), 0.005);
        let p = pos(t);
        obs.clear();
        for (i, x) in points.iter().enumerate() {
            let c = r.transpose() * (x - p);
            let (u, w) = (c.x / c.z, c.y / c.z);
            let (px, py) = (cam.fx * u + cam.cx, cam.fy * w + cam.cy);
            if !cam.contains(px, py, 2.0) {
                continue;
            }
            let n = 0.3 / cam.fx;
            obs.push(MatchedObservation {
                uv: (u + rng.normal() * n, w + rng.normal() * n),
                px: (px, py),
                world: Vector3::zeros(),
                world_cov: Matrix3::identity(),
                rel_r: Matrix3::identity(),
                rel_p: Vector3::zeros(),
                slot: Some(LandmarkSlot {
                    index: i as u32,
                    serial: 0,
                }),
                mature: false,
            });
        }
        pf.update(&obs, 0.01);
    }
    (pf, points, pos(2.0))
}
