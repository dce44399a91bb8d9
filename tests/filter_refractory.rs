//! The refractory filter against a plain reference and the stage contract.

mod common;

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::refractory::{Refractory, RefractoryParams};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// libcaer's refractory test written plainly: last time per pixel (`None` = never fired),
/// filtered if `t − last < period`, written for every event.
fn reference(sensor: SensorSize, period: i64, events: &[Event]) -> Vec<Event> {
    let mut last: Vec<Option<i64>> = vec![None; sensor.pixel_count()];
    let mut kept = Vec::new();
    for e in events {
        let i = sensor.index(e.x, e.y);
        let refractory =
            last[i].is_some_and(|l| i128::from(e.t.0) - i128::from(l) < i128::from(period));
        last[i] = Some(e.t.0);
        if !refractory {
            kept.push(*e);
        }
    }
    kept
}

fn refractory(sensor: SensorSize, period: i64) -> Refractory {
    Refractory::new(
        sensor,
        RefractoryParams {
            period: TimeDelta(period),
        },
    )
    .unwrap()
}

#[test]
fn equals_the_reference_on_real_recordings_and_other_sensors() {
    for name in common::SLICES {
        let events = common::slice(name);
        for period in [1, 100, 1000, 10_000] {
            let mut f = refractory(SensorSize::DAVIS240, period);
            let out = run_to_end(&mut f, &events);
            assert_eq!(
                out,
                reference(SensorSize::DAVIS240, period, &events),
                "{name}"
            );
            assert!(f.stats().is_conserved());
        }
    }
    for (w, h, seed) in [(346, 260, 1), (5, 300, 3), (1, 1, 5)] {
        let (sensor, events) = common::edges(w, h, 40, seed);
        let mut f = refractory(sensor, 400);
        assert_eq!(run_to_end(&mut f, &events), reference(sensor, 400, &events));
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("boxes_rotation");
    StageHarness::new(|| refractory(SensorSize::DAVIS240, 100))
        .cases(24)
        .check_filter(&events[..6000]);
    let (sensor, synth) = common::edges(346, 260, 20, 9);
    StageHarness::new(|| refractory(sensor, 500))
        .cases(24)
        .check_filter(&synth);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(7, 5).unwrap(), 0..400),
        period in prop_oneof![Just(1i64), 1i64..5_000, Just(100i64)],
    ) {
        let sensor = SensorSize::new(7, 5).unwrap();
        let mut f = refractory(sensor, period);
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, period, &events));
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let f = refractory(sensor, 100);
        common::check_off_sensor_input(f, |f| f.outside_sensor(), sensor, &common::raw_events(&raw))?;
    }
}
