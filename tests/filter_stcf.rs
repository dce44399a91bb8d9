//! The spatiotemporal correlation filter against a plain reference implementation of jAER's
//! semantics, against BAF where the two must agree, and the stage contract.

mod common;

use common::baf;

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::stcf::{Stcf, StcfParams};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// jAER's `SpatioTemporalCorrelationFilter` loop written plainly (without its
/// `letFirstEventThrough`): a 2-D map of (time, polarity) per pixel, `None` for never fired,
/// explicit neighbour loops with edge checks, strict `t − ts < window`, write after test.
fn reference(sensor: SensorSize, p: StcfParams, events: &[Event]) -> Vec<Event> {
    let (w, h) = (i64::from(sensor.width()), i64::from(sensor.height()));
    let mut map: Vec<Vec<Option<(i64, bool)>>> = vec![vec![None; w as usize]; h as usize];
    let window = i128::from(p.window.as_micros());
    let mut kept = Vec::new();
    for e in events {
        let (x, y) = (i64::from(e.x), i64::from(e.y));
        let mut count = 0;
        for ny in y - 1..=y + 1 {
            for nx in x - 1..=x + 1 {
                if (nx, ny) == (x, y) && !p.own_pixel {
                    continue;
                }
                if !(0..w).contains(&nx) || !(0..h).contains(&ny) {
                    continue;
                }
                if let Some((ts, pol)) = map[ny as usize][nx as usize] {
                    let recent = i128::from(e.t.0) - i128::from(ts) < window;
                    if recent && (!p.polarity || pol == e.polarity) {
                        count += 1;
                    }
                }
            }
        }
        map[y as usize][x as usize] = Some((e.t.0, e.polarity));
        if count >= u32::from(p.k) {
            kept.push(*e);
        }
    }
    kept
}

fn stcf(sensor: SensorSize, p: StcfParams) -> Stcf {
    Stcf::new(sensor, p).unwrap()
}

fn params(window: i64, k: u8, polarity: bool, own_pixel: bool) -> StcfParams {
    StcfParams {
        window: TimeDelta(window),
        k,
        polarity,
        own_pixel,
    }
}

#[test]
fn equals_the_reference_on_real_recordings_and_other_sensors() {
    for name in common::SLICES {
        let events = common::slice(name);
        for p in [
            StcfParams::default(),
            params(2000, 1, false, false),
            params(5000, 3, true, true),
            params(1000, 8, false, false),
        ] {
            let mut f = stcf(SensorSize::DAVIS240, p);
            let out = run_to_end(&mut f, &events);
            assert_eq!(
                out,
                reference(SensorSize::DAVIS240, p, &events),
                "{name} {p:?}"
            );
            assert!(f.stats().is_conserved());
        }
    }
    for (w, h, seed) in [
        (346, 260, 1),
        (640, 480, 2),
        (5, 300, 3),
        (300, 3, 4),
        (1, 1, 5),
    ] {
        let (sensor, events) = common::edges(w, h, 40, seed);
        for p in [StcfParams::default(), params(700, 2, false, true)] {
            let mut f = stcf(sensor, p);
            assert_eq!(
                run_to_end(&mut f, &events),
                reference(sensor, p, &events),
                "{w}x{h}"
            );
        }
    }
}

#[test]
fn with_k_1_and_no_polarity_it_is_the_background_activity_filter() {
    // BAF's map starts at 0, STCF's at "never": they agree once t ≥ window everywhere.
    for name in common::SLICES {
        let events = common::slice(name);
        for window in [500, 2000, 50_000] {
            let mut a = stcf(SensorSize::DAVIS240, params(window, 1, false, false));
            let mut b = baf(SensorSize::DAVIS240, window);
            assert_eq!(
                run_to_end(&mut a, &events),
                run_to_end(&mut b, &events),
                "{name}"
            );
        }
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("dynamic_rotation");
    StageHarness::new(|| stcf(SensorSize::DAVIS240, StcfParams::default()))
        .cases(24)
        .check_filter(&events[..6000]);
    let (sensor, synth) = common::edges(346, 260, 20, 7);
    StageHarness::new(|| stcf(sensor, params(3000, 3, false, true)))
        .cases(24)
        .check_filter(&synth);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(17, 9).unwrap(), 0..400),
        window in prop_oneof![Just(1i64), 1i64..5_000, Just(25_000i64)],
        k in 1u8..=9,
        polarity in any::<bool>(),
        own_pixel in any::<bool>(),
    ) {
        let sensor = SensorSize::new(17, 9).unwrap();
        let p = params(window, if own_pixel { k } else { k.min(8) }, polarity, own_pixel);
        let mut f = stcf(sensor, p);
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, p, &events));
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..200),
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| stcf(sensor, params(1000, 2, true, false))).cases(8).check_filter(&events);
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let f = stcf(sensor, StcfParams::default());
        common::check_off_sensor_input(f, |f| f.outside_sensor(), sensor, &common::raw_events(&raw))?;
    }
}
