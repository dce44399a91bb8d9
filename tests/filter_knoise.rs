//! The KNoise filter against dv-processing's published output on the bundled recordings, a plain
//! reference implementation of its semantics, and the stage contract.

mod common;

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::knoise::{KNoise, KNoiseParams};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// dv's `KNoiseFilter` semantics as established by `scripts/check_knoise_against_dv.py`,
/// written plainly: a memory of (time, other coordinate, polarity) per column and per row,
/// starting at (0, 0, OFF); support from columns x−1..=x+1 whose row is within ±1 and rows
/// y−1..=y+1 whose column is within ±1, `t − ts ≤ window`, same polarity; write after test.
fn reference(sensor: SensorSize, window: i64, events: &[Event]) -> Vec<Event> {
    let (w, h) = (i64::from(sensor.width()), i64::from(sensor.height()));
    let mut cols = vec![(0i64, 0i64, false); w as usize];
    let mut rows = vec![(0i64, 0i64, false); h as usize];
    let mut kept = Vec::new();
    for e in events {
        let (x, y) = (i64::from(e.x), i64::from(e.y));
        let ok = |(ts, other, pol): (i64, i64, bool), coordinate: i64| {
            i128::from(e.t.0) - i128::from(ts) <= i128::from(window)
                && pol == e.polarity
                && (other - coordinate).abs() <= 1
        };
        let mut support = false;
        for c in x - 1..=x + 1 {
            if (0..w).contains(&c) {
                support |= ok(cols[c as usize], y);
            }
        }
        for r in y - 1..=y + 1 {
            if (0..h).contains(&r) {
                support |= ok(rows[r as usize], x);
            }
        }
        cols[x as usize] = (e.t.0, y, e.polarity);
        rows[y as usize] = (e.t.0, x, e.polarity);
        if support {
            kept.push(*e);
        }
    }
    kept
}

fn knoise(sensor: SensorSize, window: i64) -> KNoise {
    KNoise::new(
        sensor,
        KNoiseParams {
            window: TimeDelta(window),
        },
    )
    .unwrap()
}

/// Events kept by `dv.noise.KNoiseFilter` (dv-processing 2.0.4) on the bundled slices, as
/// printed by `scripts/check_knoise_against_dv.py` (where they match event for event).
const DV_KEPT: [(&str, i64, usize); 8] = [
    ("boxes_rotation", 1000, 2495),
    ("boxes_rotation", 5000, 2495),
    ("dynamic_rotation", 1000, 5846),
    ("dynamic_rotation", 5000, 5966),
    ("poster_rotation", 1000, 3069),
    ("poster_rotation", 5000, 3099),
    ("shapes_rotation", 1000, 9134),
    ("shapes_rotation", 5000, 12738),
];

#[test]
fn matches_dv_processing_counts_and_the_reference_on_real_recordings() {
    for (name, window, dv_kept) in DV_KEPT {
        let events = common::slice(name);
        let mut f = knoise(SensorSize::DAVIS240, window);
        let out = run_to_end(&mut f, &events);
        assert_eq!(out.len(), dv_kept, "{name} at {window} us");
        assert_eq!(
            out,
            reference(SensorSize::DAVIS240, window, &events),
            "{name}"
        );
        assert!(f.stats().is_conserved());
    }
}

#[test]
fn matches_the_reference_on_other_sensor_sizes() {
    for (w, h, seed) in [
        (346, 260, 1),
        (640, 480, 2),
        (5, 300, 3),
        (300, 3, 4),
        (1, 1, 5),
    ] {
        let (sensor, events) = common::edges(w, h, 40, seed);
        for window in [1, 1000, 20_000] {
            let mut f = knoise(sensor, window);
            assert_eq!(
                run_to_end(&mut f, &events),
                reference(sensor, window, &events),
                "{w}x{h}"
            );
        }
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("poster_rotation");
    StageHarness::new(|| knoise(SensorSize::DAVIS240, 1000))
        .cases(24)
        .check_filter(&events[..6000]);
    let (sensor, synth) = common::edges(346, 260, 20, 8);
    StageHarness::new(|| knoise(sensor, 1000))
        .cases(24)
        .check_filter(&synth);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(13, 11).unwrap(), 0..400),
        window in prop_oneof![Just(1i64), 1i64..5_000, Just(1_000i64)],
    ) {
        let sensor = SensorSize::new(13, 11).unwrap();
        let mut f = knoise(sensor, window);
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, window, &events));
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..200),
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| knoise(sensor, 1000)).cases(8).check_filter(&events);
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let f = knoise(sensor, 1000);
        common::check_off_sensor_input(f, |f| f.outside_sensor(), sensor, &common::raw_events(&raw))?;
    }
}
