//! FastSLAM end to end on generated scenarios: determinism, accuracy against dead reckoning,
//! the H∞ filter's EKF limit, copy-on-write map sharing, PSO/GA activity, parameter checks.

use evstream::estimate::fastslam::{
    Algorithm, FastSlam, FastSlamParams, HInfParams, LandmarkUpdate, Observation, Proposal,
    PsoParams,
};
use evstream::sim::planar::{PlanarLog, Scenario, replay};
use nalgebra::{Matrix2, Vector3};

/// A small world where dead reckoning drifts (σ_v = 0.2 m/s, σ_γ = 6°) and the sensor is good.
fn easy() -> Scenario {
    Scenario {
        width: 30.0,
        height: 30.0,
        landmarks: 40,
        inset: 5.0,
        path_length: 25.0,
        sigma_v: 0.2,
        sigma_steer: 6f64.to_radians(),
        sigma_range: 0.05,
        sigma_bearing: 1f64.to_radians(),
        max_range: 12.0,
        dt: 0.1,
        observe_every: 1,
        ..Scenario::paper_50x50()
    }
}

fn dead_reckoning_rmse(log: &PlanarLog) -> f64 {
    log.dead_reckoning_rmse()
        .expect("the log records dead reckoning")
}

#[test]
fn every_algorithm_beats_dead_reckoning_on_an_easy_scenario() {
    let logs: Vec<PlanarLog> = (0..2).map(|s| easy().generate(s).unwrap()).collect();
    let dr: f64 = logs.iter().map(dead_reckoning_rmse).sum::<f64>() / 2.0;
    assert!(
        dr > 0.6,
        "the scenario must be hard for dead reckoning: {dr}"
    );
    for algo in Algorithm::ALL {
        let rmse: f64 = logs
            .iter()
            .enumerate()
            .map(|(s, log)| {
                let run = replay(log, log.filter_params(algo, 10), s as u64).unwrap();
                assert_eq!(run.stats().degenerate, 0);
                run.position_rmse(log)
            })
            .sum::<f64>()
            / 2.0;
        assert!(
            rmse < 0.35 && rmse < 0.5 * dr,
            "{}: {rmse} vs dead reckoning {dr}",
            algo.name()
        );
    }
}

/// The first `n` steps of a log.
fn head(mut log: PlanarLog, n: usize) -> PlanarLog {
    log.steps.truncate(n);
    log
}

#[test]
fn a_seed_names_one_run() {
    let log = head(easy().generate(7).unwrap(), 120);
    for algo in Algorithm::ALL {
        let a = replay(&log, log.filter_params(algo, 8), 5).unwrap();
        let b = replay(&log, log.filter_params(algo, 8), 5).unwrap();
        let c = replay(&log, log.filter_params(algo, 8), 6).unwrap();
        assert_eq!(a.estimates, b.estimates, "{}", algo.name());
        assert_eq!(a.stats(), b.stats());
        assert_ne!(a.estimates, c.estimates, "{}", algo.name());
    }
}

#[test]
fn hinf_with_an_infinite_attenuation_level_is_fastslam2() {
    let log = head(easy().generate(3).unwrap(), 200);
    let fs2 = replay(&log, log.filter_params(Algorithm::FastSlam2, 10), 1).unwrap();
    let mut params = log.filter_params(Algorithm::HInfFastSlam2, 10);
    params.landmark_update = LandmarkUpdate::HInf(HInfParams {
        gamma: 1e12,
        ..HInfParams::default()
    });
    let hinf = replay(&log, params, 1).unwrap();
    assert!(hinf.stats().hinf_updates > 0);
    assert_eq!(hinf.stats().hinf_fallbacks, 0);
    for (a, b) in fs2.estimates.iter().zip(&hinf.estimates) {
        assert!((a.mean - b.mean).norm() < 1e-6, "{} {}", a.mean, b.mean);
    }
    // With a finite γ the landmark covariances are larger than the EKF's.
    let robust = replay(&log, log.filter_params(Algorithm::HInfFastSlam2, 10), 1).unwrap();
    let trace = |r: &evstream::sim::planar::Replay| -> f64 {
        let p = &r.filter.particles()[0];
        p.map.iter().map(|(_, l)| l.cov.trace()).sum()
    };
    assert!(
        trace(&robust) > trace(&fs2),
        "{} {}",
        trace(&robust),
        trace(&fs2)
    );
}

#[test]
fn an_attenuation_level_below_the_landmark_uncertainty_falls_back_and_counts() {
    let log = head(easy().generate(4).unwrap(), 200);
    let mut params = log.filter_params(Algorithm::HInfFastSlam2, 5);
    params.landmark_update = LandmarkUpdate::HInf(HInfParams {
        gamma: 0.05,
        ..HInfParams::default()
    });
    let run = replay(&log, params, 1).unwrap();
    let s = run.stats();
    assert!(
        s.hinf_fallbacks > 0 && s.hinf_fallbacks < s.hinf_updates,
        "{s:?}"
    );
    assert!(
        run.estimates
            .iter()
            .all(|e| e.mean.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn resampled_particles_share_their_maps() {
    let log = easy().generate(5).unwrap();
    let params = log.filter_params(Algorithm::FastSlam1, 20);
    let mut f = FastSlam::new(params, log.initial_pose, 2).unwrap();
    let mut resampled = false;
    for s in &log.steps {
        f.predict(&s.ud, log.dt);
        if f.incorporate(&s.z) && f.resample_if_degenerate() {
            resampled = true;
            break;
        }
    }
    assert!(resampled);
    let ps = f.particles();
    let nodes = ps[0].map.node_count();
    assert!(nodes > 1);
    // Systematic resampling below N_eff = N/2 duplicates particles; duplicates share the
    // whole trie (every node is the same allocation).
    let shared_pairs = (0..ps.len())
        .flat_map(|i| (i + 1..ps.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| ps[i].map.shared_nodes_with(&ps[j].map) == nodes)
        .count();
    assert!(shared_pairs > 0, "some particles share their whole map");
    assert_eq!(f.stats().resamplings, 1);
    // After resampling, weights are uniform.
    let w = f.weights();
    assert!(w.iter().all(|&x| (x - 1.0 / 20.0).abs() < 1e-12));
}

#[test]
fn stats_count_what_the_log_holds() {
    let log = head(easy().generate(6).unwrap(), 200);
    let run = replay(&log, log.filter_params(Algorithm::FastSlam2, 4), 1).unwrap();
    let s = run.stats();
    let observations: usize = log.steps.iter().map(|s| s.z.len()).sum();
    let updates = log.steps.iter().filter(|s| !s.z.is_empty()).count();
    let mut ids: Vec<u32> = log
        .steps
        .iter()
        .flat_map(|s| s.z.iter().map(|o| o.id))
        .collect();
    ids.sort();
    ids.dedup();
    assert_eq!(s.observations as usize, observations);
    assert_eq!(s.updates as usize, updates);
    assert_eq!(s.predictions as usize, log.steps.len());
    assert_eq!(s.new_landmarks as usize, ids.len());
    assert!(
        run.filter
            .particles()
            .iter()
            .all(|p| p.map.len() == ids.len())
    );
    assert_eq!(s.hinf_updates, 0);
    assert_eq!(s.pso_iterations, 0);
}

#[test]
fn pso_ga_sampling_runs_when_the_set_degenerates() {
    let log = Scenario {
        path_length: 5.0,
        ..Scenario::paper_50x50()
    }
    .generate(2)
    .unwrap();
    let run = replay(&log, log.filter_params(Algorithm::PsoHInfFastSlam2, 6), 3).unwrap();
    let s = run.stats();
    assert!(s.pso_iterations > 0 && s.pso_replacements > 0, "{s:?}");
    assert!(s.pso_iterations <= 5 * s.updates);
    assert!(run.position_rmse(&log) < 0.5);
}

#[test]
fn estimate_is_the_weighted_mean_and_mixture_covariance() {
    let log = easy().generate(8).unwrap();
    let mut params = log.filter_params(Algorithm::FastSlam2, 12);
    params.resample_threshold = 1e-9; // never resample: keep unequal weights
    let mut f = FastSlam::new(params, log.initial_pose, 4).unwrap();
    for s in &log.steps[..60] {
        f.step(&s.ud, log.dt, &s.z);
    }
    f.predict(&log.steps[60].ud, log.dt); // FastSLAM 2.0: per-particle covariance ≠ 0
    let w = f.weights();
    assert!(
        w.iter().any(|&x| (x - w[0]).abs() > 1e-6),
        "weights should differ"
    );
    let ps = f.particles();
    let mean_xy: nalgebra::Vector2<f64> = ps.iter().zip(&w).map(|(p, &wi)| p.pose.xy() * wi).sum();
    let est = f.estimate();
    assert!((est.mean.xy() - mean_xy).norm() < 1e-12);
    let mut cov = nalgebra::Matrix3::zeros();
    for (p, &wi) in ps.iter().zip(&w) {
        let d = p.pose - est.mean;
        cov += (p.pose_cov + d * d.transpose()) * wi;
    }
    assert!((est.cov - cov).norm() < 1e-12 * cov.norm().max(1.0));
    assert!(ps.iter().all(|p| p.pose_cov.trace() > 0.0));
}

#[test]
fn parameters_are_checked() {
    let ok = FastSlamParams::paper003(Algorithm::PsoHInfFastSlam2, 5);
    assert!(ok.validate().is_ok());
    assert_eq!(FastSlamParams::default(), ok.clone_with(10));
    let bad = [
        FastSlamParams { particles: 0, ..ok },
        FastSlamParams {
            obs_cov: Matrix2::new(1.0, 2.0, 2.0, 1.0),
            ..ok
        },
        FastSlamParams {
            control_cov: Matrix2::new(1.0, 0.5, 0.0, 1.0),
            ..ok
        },
        FastSlamParams {
            resample_threshold: 0.0,
            ..ok
        },
        FastSlamParams {
            proposal: Proposal::MotionModel,
            ..ok
        },
        FastSlamParams {
            landmark_update: LandmarkUpdate::HInf(HInfParams {
                gamma: -1.0,
                ..HInfParams::default()
            }),
            ..ok
        },
        FastSlamParams {
            landmark_update: LandmarkUpdate::HInf(HInfParams {
                margin: 1.0,
                ..HInfParams::default()
            }),
            ..ok
        },
        FastSlamParams {
            pso: Some(PsoParams {
                alpha_start: 1.5,
                ..PsoParams::default()
            }),
            ..ok
        },
        FastSlamParams {
            pso: Some(PsoParams {
                max_iterations: 0,
                ..PsoParams::default()
            }),
            ..ok
        },
        FastSlamParams {
            motion: evstream::estimate::fastslam::MotionModel::Bicycle { wheelbase: 0.0 },
            ..ok
        },
    ];
    for p in bad {
        let e = p.validate().unwrap_err();
        assert_eq!(e.stage, "fastslam");
        assert!(FastSlam::new(p, Vector3::zeros(), 0).is_err(), "{e}");
    }
}

trait WithParticles {
    fn clone_with(&self, n: usize) -> Self;
}

impl WithParticles for FastSlamParams {
    fn clone_with(&self, n: usize) -> Self {
        FastSlamParams {
            particles: n,
            ..*self
        }
    }
}

#[test]
fn degenerate_observations_are_counted_not_fatal() {
    let params = FastSlamParams::paper003(Algorithm::FastSlam1, 3);
    let mut f = FastSlam::new(params, Vector3::zeros(), 0).unwrap();
    // A landmark at zero range cannot be initialised; one at 5 m can; a later observation of
    // it from on top of it cannot be used.
    let zero = Observation {
        range: 0.0,
        bearing: 0.0,
        id: 1,
    };
    let far = Observation {
        range: 5.0,
        bearing: 0.0,
        id: 2,
    };
    f.update(&[zero, far]);
    assert_eq!(f.stats().degenerate, 3);
    assert!(f.particles().iter().all(|p| p.map.len() == 1));
    f.update(&[]);
    assert_eq!(f.stats().updates, 1);
    let e = f.estimate();
    assert!(e.mean.iter().all(|v| v.is_finite()));
}
