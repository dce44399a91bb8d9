//! FEMF-8N against a literal implementation of paper 004's equations (explicit per-window
//! tensors of polarity vectors, eq. 4 summed slot by slot), its latency promise, and the stage
//! contract.

mod common;

use std::collections::HashMap;

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::filter::femf8n::{Femf8n, Femf8nParams};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// The algorithm as the module docs state it, with nothing packed: for each window, the event
/// meta tensor `T[x][y]` = the polarities of the pixel's last `k` events, newest first (`None`
/// for an empty slot); for each event, `dist_h = Σ over the 8 neighbours on the sensor (and 1 per
/// slot for each neighbour off the sensor, which never matches) Σ over slots of [A ≠ B or either
/// empty]`; keep iff `dist_h ≤ t_dist`. Input must be time-sorted.
fn reference(sensor: SensorSize, p: Femf8nParams, events: &[Event]) -> Vec<Event> {
    let k = usize::from(p.k);
    let dt = i128::from(p.window.as_micros());
    let window = |e: &Event| (i128::from(e.t.0)).div_euclid(dt);
    let (w, h) = (i32::from(sensor.width()), i32::from(sensor.height()));
    // Per window, per pixel (row-major), the polarity vector.
    let mut tensors: HashMap<i128, Vec<Vec<bool>>> = HashMap::new();
    for e in events {
        let bar = &mut tensors
            .entry(window(e))
            .or_insert_with(|| vec![Vec::new(); sensor.pixel_count()])[sensor.index(e.x, e.y)];
        bar.insert(0, e.polarity); // newest first
        bar.truncate(k);
    }
    let none: Vec<bool> = Vec::new();
    let bar = |t: Option<&Vec<Vec<bool>>>, x: i32, y: i32| -> Vec<bool> {
        match t {
            Some(t) if (0..w).contains(&x) && (0..h).contains(&y) => {
                t[(y * w + x) as usize].clone()
            }
            _ => none.clone(),
        }
    };
    let mut kept = Vec::new();
    for e in events {
        let win = window(e);
        let (a, b) = (tensors.get(&win), tensors.get(&(win - 1)));
        let mut dist = 0u32;
        for dy in -1..=1 {
            for dx in -1..=1 {
                if (dx, dy) == (0, 0) {
                    continue;
                }
                let (x, y) = (i32::from(e.x) + dx, i32::from(e.y) + dy);
                let (bar_a, bar_b) = (bar(a, x, y), bar(b, x, y));
                for j in 0..k {
                    let same = matches!((bar_a.get(j), bar_b.get(j)), (Some(x), Some(y)) if x == y);
                    dist += u32::from(!same);
                }
            }
        }
        if dist <= u32::from(p.t_dist) {
            kept.push(*e);
        }
    }
    kept
}

fn femf(sensor: SensorSize, p: Femf8nParams) -> Femf8n {
    Femf8n::new(sensor, p).unwrap()
}

fn params(window_us: i64, k: u8, t_dist: u16) -> Femf8nParams {
    Femf8nParams {
        window: TimeDelta(window_us),
        k,
        t_dist,
    }
}

#[test]
fn equals_the_literal_equations_on_real_recordings_and_other_sensors() {
    for name in common::SLICES {
        let events = common::slice(name);
        for p in [
            Femf8nParams::default(),
            Femf8nParams::with_k(1),
            Femf8nParams::with_k(10),
            params(2000, 5, 30),
        ] {
            let mut f = femf(SensorSize::DAVIS240, p);
            let out = run_to_end(&mut f, &events);
            assert_eq!(
                out,
                reference(SensorSize::DAVIS240, p, &events),
                "{name} {p:?}"
            );
            assert!(f.stats().is_conserved());
        }
    }
    for (w, h, seed) in [(346, 260, 1), (5, 300, 3), (300, 3, 4), (1, 1, 5)] {
        let (sensor, events) = common::edges(w, h, 30, seed);
        for p in [
            Femf8nParams::default(),
            params(3000, 2, 12),
            params(20_000, 16, 127),
        ] {
            let mut f = femf(sensor, p);
            assert_eq!(
                run_to_end(&mut f, &events),
                reference(sensor, p, &events),
                "{w}x{h} {p:?}"
            );
        }
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("shapes_rotation");
    StageHarness::new(|| femf(SensorSize::DAVIS240, params(2000, 5, 39)))
        .cases(24)
        .check_filter(&events[..8000]);
    let (sensor, synth) = common::edges(346, 260, 30, 11);
    StageHarness::new(|| femf(sensor, params(5000, 3, 23)))
        .cases(24)
        .check_filter(&synth);
}

/// Fed one event at a time: everything before the open window has left (or been filtered),
/// the held events are exactly those of the open window, and the watermark is the oldest of them.
fn check_latency(
    sensor: SensorSize,
    p: Femf8nParams,
    events: &[Event],
) -> Result<(), TestCaseError> {
    let mut f = femf(sensor, p);
    let dt = p.window.as_micros();
    let mut out = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let before = out.len();
        f.process(std::slice::from_ref(e), &mut out);
        let w = e.t.0.div_euclid(dt);
        for o in &out[before..] {
            prop_assert!(
                o.t.0.div_euclid(dt) < w,
                "an event left before its window ended"
            );
        }
        let in_window: Vec<&Event> = events[..=i]
            .iter()
            .filter(|x| x.t.0.div_euclid(dt) == w)
            .collect();
        prop_assert_eq!(f.stats().held(), in_window.len() as u64);
        prop_assert_eq!(f.held(), in_window.len());
        let oldest = in_window.iter().map(|x| x.t).min().unwrap();
        prop_assert_eq!(f.output_watermark(Timestamp::MAX), oldest);
        prop_assert_eq!(f.output_watermark(Timestamp::MIN), Timestamp::MIN);
    }
    f.flush(&mut out);
    prop_assert_eq!(f.stats().held(), 0);
    prop_assert_eq!(f.output_watermark(Timestamp(7)), Timestamp(7));
    prop_assert_eq!(out, reference(sensor, p, events));
    Ok(())
}

#[test]
fn events_leave_at_most_one_window_late_on_a_real_recording() {
    let events = common::slice("poster_rotation");
    check_latency(SensorSize::DAVIS240, params(1000, 5, 39), &events[..3000]).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_literal_equations_on_generated_streams(
        events in clustered_events(SensorSize::new(13, 9).unwrap(), 0..400),
        window in prop_oneof![Just(1i64), 1i64..5_000, Just(10_000i64)],
        k in 1u8..=16,
        slack in 0u16..96,
    ) {
        let sensor = SensorSize::new(13, 9).unwrap();
        let p = params(window, k, (8 * u16::from(k) - 1).saturating_sub(slack));
        let mut f = femf(sensor, p);
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, p, &events));
    }

    #[test]
    fn latency_and_watermark_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 1..200),
        window in 1i64..3_000,
    ) {
        check_latency(SensorSize::new(9, 7).unwrap(), params(window, 3, 23), &events)?;
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..200),
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| femf(sensor, params(1000, 5, 39))).cases(8).check_filter(&events);
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
        window in prop_oneof![Just(1i64), 1i64..100_000, Just(i64::MAX)],
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let events: Vec<Event> = raw.iter().map(|&(t, x, y, p)| Event::new(Timestamp(t), x, y, p)).collect();
        let mut f = femf(sensor, params(window, 5, 39));
        let out = run_to_end(&mut f, &events);
        let outside = events.iter().filter(|e| !sensor.contains(e.x, e.y)).count() as u64;
        prop_assert_eq!(f.outside_sensor(), outside);
        prop_assert!(f.stats().is_conserved());
        prop_assert!(out.iter().all(|e| sensor.contains(e.x, e.y)));
        // Output keeps input order (a subsequence of it).
        let mut rest = events.iter();
        prop_assert!(out.iter().all(|o| rest.any(|e| e == o)));
    }
}
