//! `tune::anneal`: bounds, integer parameters, the cooling schedule, acceptance, determinism for
//! any thread count, and that it actually minimises.

use evstream::tune::anneal::{AnnealError, AnnealParams, Param, anneal, anneal_with};
use evstream::tune::parallel::{Parallel, par_map};
use proptest::prelude::*;

fn space() -> Vec<Param> {
    vec![
        Param::real("x", -5.0, 5.0),
        Param::integer("n", 0, 40),
        Param::real("w", 0.0, 1.0),
    ]
}

/// A multimodal cost with its global minimum 0 at (1.5, 17, 0.25).
fn rastrigin(v: &[f64]) -> f64 {
    let (x, n, w) = (v[0] - 1.5, (v[1] - 17.0) / 4.0, (v[2] - 0.25) * 10.0);
    [x, n, w]
        .iter()
        .map(|z| z * z + 1.0 - (std::f64::consts::TAU * z).cos())
        .sum()
}

#[test]
fn schedule_history_and_best() {
    let s = AnnealParams {
        epochs: 60,
        seed: 3,
        ..AnnealParams::default()
    };
    let mut seen = Vec::new();
    let r = anneal(&space(), &s, None, |v| {
        let c = rastrigin(v);
        seen.push((v.to_vec(), c));
        c
    })
    .unwrap();
    assert_eq!(r.history.len(), 60);
    assert_eq!(r.evaluations, 61);
    assert_eq!(seen.len(), 61);
    for (i, e) in r.history.iter().enumerate() {
        assert!((e.temperature - 0.955f64.powi(i as i32)).abs() < 1e-12);
    }
    // The best is the minimum of everything evaluated (earliest among equals), and the best
    // curve is its running minimum.
    let min = seen.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    assert_eq!(r.best_cost, min);
    let first = seen.iter().find(|x| x.1 == min).unwrap();
    assert_eq!(r.best, first.0);
    let mut running = seen[0].1;
    for (e, s) in r.history.iter().zip(&seen[1..]) {
        running = running.min(s.1);
        assert_eq!(e.best, running);
        assert_eq!(e.candidate, s.1);
        if e.accepted {
            assert_eq!(e.current, e.candidate);
        }
    }
    assert_eq!(r.start, seen[0].0);
}

#[test]
fn it_minimises_a_multimodal_function() {
    // Random starts; 150 epochs of the paper's schedule with 8 candidates per epoch.
    let mut wins = 0;
    for seed in 0..10 {
        let s = AnnealParams {
            candidates: 8,
            seed,
            ..AnnealParams::default()
        };
        let r = anneal(&space(), &s, None, rastrigin).unwrap();
        assert!(r.best_cost <= r.start_cost);
        if r.best_cost < 1.0 {
            wins += 1;
        }
    }
    // Random search with the same 1 201 evaluations rarely gets below 1 on this function.
    assert!(wins >= 8, "{wins}/10 runs reached J < 1");
}

#[test]
fn zero_temperature_never_goes_uphill_and_high_temperature_does() {
    let cold = AnnealParams {
        upsilon0: 1e-300,
        sigma: 1e299, // perturbations still of the order of the range
        epochs: 200,
        seed: 9,
        ..AnnealParams::default()
    };
    let r = anneal(&space(), &cold, None, rastrigin).unwrap();
    assert!(r.history.windows(2).all(|w| w[1].current <= w[0].current));
    assert!(
        r.history
            .iter()
            .all(|e| !e.accepted || e.candidate <= e.current)
    );
    // At Υ = 1 with costs of order 0.01 apart, almost every worse candidate is accepted.
    let hot = AnnealParams {
        eta: 1.0,
        epochs: 200,
        seed: 9,
        ..AnnealParams::default()
    };
    let r = anneal(&space(), &hot, None, |v| rastrigin(v) * 0.001).unwrap();
    let uphill = r
        .history
        .iter()
        .filter(|e| e.accepted && e.candidate > e.best)
        .count();
    assert!(uphill > 100, "{uphill}");
}

#[test]
fn bit_identical_for_any_thread_count() {
    let s = AnnealParams {
        epochs: 40,
        candidates: 6,
        seed: 77,
        ..AnnealParams::default()
    };
    let reference = anneal(&space(), &s, None, rastrigin).unwrap();
    for threads in [1, 2, 3, 8] {
        let mut cost = Parallel {
            cost: rastrigin,
            threads,
        };
        let r = anneal_with(&space(), &s, None, &mut cost).unwrap();
        assert_eq!(r, reference, "{threads} threads");
        // Bitwise, not only `==` (which would equate 0.0 and -0.0).
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.best), bits(&reference.best));
    }
    let other = anneal(&space(), &AnnealParams { seed: 78, ..s }, None, rastrigin).unwrap();
    assert_ne!(other.history, reference.history);
}

#[test]
fn par_map_keeps_index_order() {
    for threads in [0, 1, 2, 5] {
        let v = par_map(threads, 37, |i| i * i);
        assert_eq!(v, (0..37).map(|i| i * i).collect::<Vec<_>>());
    }
    assert!(par_map(3, 0, |i| i).is_empty());
}

#[test]
fn bad_settings_are_errors() {
    let s = AnnealParams::default();
    let c = |_: &[f64]| 0.0;
    assert_eq!(anneal(&[], &s, None, c).unwrap_err(), AnnealError::Empty);
    let inverted = [Param::real("x", 1.0, 0.0)];
    assert!(matches!(
        anneal(&inverted, &s, None, c),
        Err(AnnealError::Param { index: 0, .. })
    ));
    let nan = [Param::real("x", f64::NAN, 1.0)];
    assert!(anneal(&nan, &s, None, c).is_err());
    let frac = [Param {
        integer: true,
        ..Param::real("n", 0.5, 3.0)
    }];
    assert!(anneal(&frac, &s, None, c).is_err());
    for bad in [
        AnnealParams { eta: 0.0, ..s },
        AnnealParams { eta: 1.5, ..s },
        AnnealParams { sigma: -1.0, ..s },
        AnnealParams {
            upsilon0: f64::INFINITY,
            ..s
        },
        AnnealParams { candidates: 0, ..s },
    ] {
        assert!(matches!(
            anneal(&space(), &bad, None, c),
            Err(AnnealError::Settings(_))
        ));
    }
    assert_eq!(
        anneal(&space(), &s, Some(&[0.0, 1.0]), c).unwrap_err(),
        AnnealError::Start { index: 2 }
    );
    assert_eq!(
        anneal(&space(), &s, Some(&[0.0, 41.0, 0.5]), c).unwrap_err(),
        AnnealError::Start { index: 1 }
    );
}

#[test]
fn non_finite_costs_are_never_preferred() {
    let s = AnnealParams {
        epochs: 50,
        seed: 5,
        ..AnnealParams::default()
    };
    // NaN on half of the space: the search must not settle there.
    let r = anneal(&space(), &s, Some(&[-4.0, 0.0, 0.5]), |v| {
        if v[0] > 0.0 { f64::NAN } else { -v[0] }
    })
    .unwrap();
    assert!(r.best[0] <= 0.0 && r.best_cost.is_finite());
    assert!(r.history.iter().all(|e| e.current.is_finite()));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every candidate is inside the bounds, integer parameters are integers, and the start is
    /// projected.
    #[test]
    fn candidates_stay_in_bounds(
        seed in any::<u64>(),
        bounds in prop::collection::vec((-100i64..100, 0i64..50, any::<bool>()), 1..6),
        sigma in 0.0f64..3.0,
        candidates in 1usize..4,
    ) {
        let space: Vec<Param> = bounds
            .iter()
            .enumerate()
            .map(|(i, &(lo, w, int))| {
                let name = format!("p{i}");
                if int { Param::integer(&name, lo, lo + w) } else { Param::real(&name, lo as f64, (lo + w) as f64) }
            })
            .collect();
        let s = AnnealParams { epochs: 30, sigma, candidates, seed, ..AnnealParams::default() };
        let mut ok = true;
        let r = anneal(&space, &s, None, |v| {
            for (x, p) in v.iter().zip(&space) {
                ok &= *x >= p.lo && *x <= p.hi && (!p.integer || x.fract() == 0.0);
            }
            v.iter().map(|x| x.abs()).sum()
        }).unwrap();
        prop_assert!(ok);
        prop_assert_eq!(r.evaluations, 1 + 30 * candidates);
    }
}

#[test]
fn restart_returns_the_walk_to_the_best_so_far() {
    let plain = AnnealParams {
        epochs: 80,
        seed: 11,
        ..AnnealParams::default()
    };
    let r0 = anneal(&space(), &plain, None, rastrigin).unwrap();
    let period = 5;
    let s = AnnealParams {
        restart: period,
        ..plain
    };
    let mut seen = Vec::new();
    let r = anneal(&space(), &s, None, |v| {
        seen.push(v.to_vec());
        rastrigin(v)
    })
    .unwrap();
    // Before the first restart epoch, the same walk as without restarts.
    assert_eq!(r.history[..period], r0.history[..period]);
    let mut restarts = 0;
    for i in 1..r.history.len() {
        let (prev, e) = (r.history[i - 1], r.history[i]);
        let from = if i % period == 0 && prev.best < prev.current {
            restarts += 1;
            prev.best
        } else {
            prev.current
        };
        // The walk continues from `from`: kept unless the candidate was accepted.
        if !e.accepted {
            assert_eq!(e.current, from, "epoch {i}");
        } else {
            assert_eq!(e.current, e.candidate, "epoch {i}");
        }
    }
    assert!(restarts > 0, "the hot walk never drifted above its best");
    // The best-so-far is still the minimum of everything evaluated.
    let min = seen
        .iter()
        .map(|v| rastrigin(v))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(r.best_cost, min);
    // Restarts draw no random number: a period longer than the run is the plain walk.
    let never = anneal(
        &space(),
        &AnnealParams {
            restart: 1000,
            ..plain
        },
        None,
        rastrigin,
    )
    .unwrap();
    assert_eq!(never.history, r0.history);
}
