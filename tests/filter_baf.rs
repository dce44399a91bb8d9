//! The background-activity filter against an independent reference, dv-processing's published
//! output on the bundled recordings, and the stage contract.

mod common;

use common::baf;

use evstream::event::{Event, SensorSize};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// dv-processing's semantics written as plainly as possible: a 2-D map of i64 starting at 0,
/// explicit neighbour loops with edge checks, `t − ts < window`, write after test.
fn reference(sensor: SensorSize, window: i64, events: &[Event]) -> Vec<Event> {
    let (w, h) = (i64::from(sensor.width()), i64::from(sensor.height()));
    let mut map = vec![vec![0i64; w as usize]; h as usize];
    let mut kept = Vec::new();
    for e in events {
        let (x, y) = (i64::from(e.x), i64::from(e.y));
        let mut support = false;
        for ny in y - 1..=y + 1 {
            for nx in x - 1..=x + 1 {
                if (nx, ny) != (x, y) && (0..w).contains(&nx) && (0..h).contains(&ny) {
                    support |= e.t.0 - map[ny as usize][nx as usize] < window;
                }
            }
        }
        map[y as usize][x as usize] = e.t.0;
        if support {
            kept.push(*e);
        }
    }
    kept
}

/// Events kept by `dv.noise.BackgroundActivityNoiseFilter` (dv-processing 2.0.4) on the bundled
/// slices, as printed by `scripts/check_baf_against_dv.py` (where they match event for event).
const DV_KEPT: [(&str, i64, usize); 8] = [
    ("boxes_rotation", 2000, 21435),
    ("boxes_rotation", 10000, 26438),
    ("dynamic_rotation", 2000, 24493),
    ("dynamic_rotation", 10000, 27916),
    ("poster_rotation", 2000, 17903),
    ("poster_rotation", 10000, 26521),
    ("shapes_rotation", 2000, 16191),
    ("shapes_rotation", 10000, 19448),
];

#[test]
fn matches_dv_processing_counts_and_the_reference_on_real_recordings() {
    for (name, window, dv_kept) in DV_KEPT {
        let events = common::slice(name);
        let mut f = baf(SensorSize::DAVIS240, window);
        let out = run_to_end(&mut f, &events);
        assert_eq!(out.len(), dv_kept, "{name} at {window} us");
        assert_eq!(
            out,
            reference(SensorSize::DAVIS240, window, &events),
            "{name}"
        );
        assert_eq!(f.stats().items_in, events.len() as u64);
        assert!(f.stats().is_conserved());
    }
}

#[test]
fn matches_the_reference_on_other_sensor_sizes() {
    for (w, h, seed) in [(346, 260, 1), (640, 480, 2), (5, 300, 3), (300, 3, 4)] {
        let (sensor, events) = common::edges(w, h, 60, seed);
        for window in [1, 700, 2000, 50_000] {
            let mut f = baf(sensor, window);
            assert_eq!(
                run_to_end(&mut f, &events),
                reference(sensor, window, &events),
                "{w}x{h} {window}"
            );
        }
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("shapes_rotation");
    StageHarness::new(|| baf(SensorSize::DAVIS240, 2000))
        .cases(24)
        .check_filter(&events[..6000]);
    let (sensor, synth) = common::edges(346, 260, 20, 7);
    StageHarness::new(|| baf(sensor, 2000))
        .cases(24)
        .check_filter(&synth);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(23, 11).unwrap(), 0..400),
        window in prop_oneof![Just(1i64), 1i64..5_000, Just(2_000i64)],
    ) {
        let sensor = SensorSize::new(23, 11).unwrap();
        let mut f = baf(sensor, window);
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, window, &events));
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..200),
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| baf(sensor, 1000)).cases(8).check_filter(&events);
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let f = baf(sensor, 2000);
        common::check_off_sensor_input(f, |f| f.outside_sensor(), sensor, &common::raw_events(&raw))?;
    }
}
