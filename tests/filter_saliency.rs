//! Saliency sampling against an independent reference (the predecessor found by searching the
//! whole history instead of a surface of active events), the keep-fraction identity of the
//! adaptive threshold, and the stage contract, on real recordings, other sensor sizes and
//! generated streams.

mod common;

use std::collections::HashMap;

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::filter::saliency::{Saliency, SaliencyParams};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

fn sampler(sensor: SensorSize, p: SaliencyParams) -> Saliency {
    Saliency::new(sensor, p).unwrap()
}

/// Paper 000 §3.5 with the documented predecessor, written plainly: a hash map from pixel to the
/// time of the last event processed there; for every pixel of the `(2ρ+1)²` neighbourhood that
/// has one, a candidate; the predecessor is the latest candidate, the nearest among equally
/// late ones. `S = Δt · (|Δx| + |Δy|) · (1 / (σ_t σ_xy))`, `+∞` without a predecessor; keep iff
/// `S > τ`, with the adaptive update after every on-sensor event.
fn reference(sensor: SensorSize, p: SaliencyParams, events: &[Event]) -> Vec<bool> {
    let rho = i32::from(p.radius);
    let inv = 1.0 / (p.sigma_t.as_micros() as f64 * p.sigma_xy);
    let (up, down) = match p.keep {
        Some(q) => ((p.rate * (1.0 - q)).exp(), (-p.rate * q).exp()),
        None => (1.0, 1.0),
    };
    let mut tau = p.tau;
    let mut last: HashMap<(i32, i32), i64> = HashMap::new();
    let mut keep = Vec::with_capacity(events.len());
    for e in events {
        if !sensor.contains(e.x, e.y) {
            keep.push(false);
            continue;
        }
        let (x, y) = (i32::from(e.x), i32::from(e.y));
        let mut best: Option<(i64, i32)> = None;
        for dy in -rho..=rho {
            for dx in -rho..=rho {
                if let Some(&t) = last.get(&(x + dx, y + dy)) {
                    let d = dx.abs() + dy.abs();
                    best = match best {
                        Some((bt, bd)) if bt > t || (bt == t && bd <= d) => Some((bt, bd)),
                        _ => Some((t, d)),
                    };
                }
            }
        }
        last.insert((x, y), e.t.0);
        let s = match best {
            None => f64::INFINITY,
            Some((t, d)) => e.t.0.saturating_sub(t) as f64 * f64::from(d) * inv,
        };
        let kept = s > tau;
        if p.keep.is_some() {
            tau = (tau * if kept { up } else { down }).clamp(1e-12, 1e12);
        }
        keep.push(kept);
    }
    keep
}

fn kept_by_reference(sensor: SensorSize, p: SaliencyParams, events: &[Event]) -> Vec<Event> {
    events
        .iter()
        .zip(reference(sensor, p, events))
        .filter(|(_, k)| *k)
        .map(|(e, _)| *e)
        .collect()
}

#[test]
fn matches_the_reference_on_real_recordings() {
    for (k, name) in common::SLICES.into_iter().enumerate() {
        let events = common::slice(name);
        for p in [
            SaliencyParams::default(),
            SaliencyParams::fixed([0.5, 2.0, 8.0, 0.0][k]),
            SaliencyParams {
                radius: 2 + k as u16,
                sigma_t: TimeDelta(250),
                sigma_xy: 1.5,
                ..SaliencyParams::adaptive(0.1 + 0.2 * k as f64)
            },
        ] {
            let mut s = sampler(SensorSize::DAVIS240, p);
            assert_eq!(
                run_to_end(&mut s, &events),
                kept_by_reference(SensorSize::DAVIS240, p, &events),
                "{name} {p:?}"
            );
        }
    }
}

#[test]
fn matches_the_reference_on_other_sensor_sizes() {
    for (w, h, seed) in [(346, 260, 1), (5, 300, 3), (300, 3, 4), (2, 2, 5)] {
        let (sensor, events) = common::edges(w, h, 30, seed);
        let events = &events[..events.len().min(2000)];
        for p in [
            SaliencyParams::default(),
            SaliencyParams::fixed(0.3),
            SaliencyParams {
                radius: 3,
                ..SaliencyParams::adaptive(0.5)
            },
        ] {
            let mut s = sampler(sensor, p);
            assert_eq!(
                run_to_end(&mut s, events),
                kept_by_reference(sensor, p, events),
                "{w}x{h} {p:?}"
            );
        }
    }
}

#[test]
fn the_adaptive_threshold_keeps_the_target_fraction_on_real_recordings() {
    for name in common::SLICES {
        let events = common::slice(name);
        for q in [0.1, 0.3, 0.5] {
            let p = SaliencyParams::adaptive(q);
            let mut s = sampler(SensorSize::DAVIS240, p);
            let kept = run_to_end(&mut s, &events).len() as f64;
            let n = events.len() as f64;
            // The identity ln(τ_end/τ_start) = η (K − qN), exact up to rounding while τ is not
            // clamped (it is not here: τ stays within a few decades of 1).
            let predicted = (s.tau() / p.tau).ln() / p.rate;
            assert!(
                (predicted - (kept - q * n)).abs() < 1e-6 * n,
                "{name} q={q}: {predicted} vs {}",
                kept - q * n
            );
            // And the fraction itself: within 2 % of the target on 20 000–30 000 events.
            assert!(
                (kept / n - q).abs() < 0.02,
                "{name} q={q}: kept {}",
                kept / n
            );
        }
    }
}

#[test]
fn a_higher_fixed_threshold_keeps_a_subset() {
    let events = common::slice("poster_rotation");
    let mut previous: Option<Vec<Event>> = None;
    for tau in [0.0, 0.01, 0.1, 1.0, 10.0, 100.0] {
        let mut s = sampler(SensorSize::DAVIS240, SaliencyParams::fixed(tau));
        let out = run_to_end(&mut s, &events);
        if let Some(prev) = &previous {
            let mut rest = prev.iter();
            assert!(out.iter().all(|e| rest.any(|p| p == e)), "τ = {tau}");
            assert!(out.len() <= prev.len());
        }
        previous = Some(out);
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("boxes_rotation");
    StageHarness::new(|| sampler(SensorSize::DAVIS240, SaliencyParams::default()))
        .cases(16)
        .check_filter(&events[..8000]);
    let (sensor, synth) = common::edges(346, 260, 10, 12);
    StageHarness::new(|| sampler(sensor, SaliencyParams::fixed(0.5)))
        .cases(16)
        .check_filter(&synth[..synth.len().min(15_000)]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(23, 11).unwrap(), 0..300),
        radius in 1u16..=4,
        sigma_t in 1i64..5_000,
        keep in prop_oneof![Just(None), (0.05f64..=1.0).prop_map(Some)],
        tau in prop_oneof![Just(0.0), 0.0f64..50.0],
        rate in 0.001f64..=1.0,
    ) {
        let sensor = SensorSize::new(23, 11).unwrap();
        let p = SaliencyParams {
            sigma_t: TimeDelta(sigma_t),
            radius,
            tau: if keep.is_some() { tau.max(1e-3) } else { tau },
            keep,
            rate,
            ..SaliencyParams::default()
        };
        let mut s = sampler(sensor, p);
        prop_assert_eq!(run_to_end(&mut s, &events), kept_by_reference(sensor, p, &events));
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..300),
        keep in 0.05f64..=1.0,
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| sampler(sensor, SaliencyParams::adaptive(keep))).cases(8).check_filter(&events);
    }

    #[test]
    fn any_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..400),
        radius in 1u16..=7,
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let events: Vec<Event> = raw.iter().map(|&(t, x, y, p)| Event::new(Timestamp(t), x, y, p)).collect();
        let p = SaliencyParams { radius, ..SaliencyParams::default() };
        let mut s = sampler(sensor, p);
        let out = run_to_end(&mut s, &events);
        let outside = events.iter().filter(|e| !sensor.contains(e.x, e.y)).count() as u64;
        prop_assert_eq!(s.outside_sensor(), outside);
        prop_assert!(s.stats().is_conserved());
        prop_assert!(out.iter().all(|e| sensor.contains(e.x, e.y)));
        prop_assert!(s.tau().is_finite() && s.tau() > 0.0);
        prop_assert_eq!(run_to_end(&mut sampler(sensor, p), &events), kept_by_reference(sensor, p, &events));
    }
}
