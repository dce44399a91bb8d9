//! The hot-pixel filter on streams with injected hot pixels (it must find exactly them), against
//! a plain reference, and the stage contract.

mod common;

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::filter::hot_pixel::{HotPixel, HotPixelParams};
use evstream::sim::{MovingEdges, noise};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

/// libcaer's hot-pixel learning written plainly: count every on-sensor event from the first
/// one until (and including) the first later than `t₀ + calibration`, then mask pixels with at
/// least `min_count`; events pass during calibration (or not) unless already masked.
fn reference(sensor: SensorSize, p: HotPixelParams, events: &[Event]) -> Vec<Event> {
    let mut counts = vec![0u64; sensor.pixel_count()];
    let mut mask = vec![false; sensor.pixel_count()];
    let mut end: Option<i128> = None;
    let mut done = false;
    let mut kept = Vec::new();
    for e in events {
        if !sensor.contains(e.x, e.y) {
            continue;
        }
        let i = sensor.index(e.x, e.y);
        let mut calibrating = false;
        if !done {
            let end = *end.get_or_insert(i128::from(e.t.0) + i128::from(p.calibration.as_micros()));
            counts[i] += 1;
            if i128::from(e.t.0) > end {
                for (m, &c) in mask.iter_mut().zip(&counts) {
                    *m = c >= u64::from(p.min_count);
                }
                done = true;
            } else {
                calibrating = true;
            }
        }
        if !mask[i] && (!calibrating || p.pass_during_calibration) {
            kept.push(*e);
        }
    }
    kept
}

fn params(calibration_us: i64, min_count: u32, pass: bool) -> HotPixelParams {
    HotPixelParams {
        calibration: TimeDelta(calibration_us),
        min_count,
        pass_during_calibration: pass,
    }
}

#[test]
fn finds_exactly_the_injected_hot_pixels_and_removes_only_their_events() {
    for (w, h, seed) in [(64u16, 48u16, 1u64), (346, 260, 2), (31, 7, 3)] {
        let sensor = SensorSize::new(w, h).unwrap();
        let duration = TimeDelta::from_millis(600);
        let signal = MovingEdges::new(sensor, duration, seed).generate();
        let noisy =
            noise::add_background_activity(&signal, sensor, 5.0, Timestamp(0), duration, seed);
        let hot = noise::add_hot_pixels(&noisy, sensor, 6, 3000.0, Timestamp(0), duration, seed);
        let events: Vec<Event> = hot.stream.iter().map(|l| l.event).collect();
        // 200 ms of calibration; a hot pixel fires ~600 times in it, an edge pixel far fewer.
        let p = params(200_000, 300, true);
        let mut f = HotPixel::new(sensor, p).unwrap();
        let out = run_to_end(&mut f, &events);
        let mut found: Vec<(u16, u16)> = f.hot_pixels().collect();
        let mut injected = hot.pixels.clone();
        found.sort_unstable();
        injected.sort_unstable();
        assert_eq!(found, injected, "{w}x{h}");
        assert_eq!(out, reference(sensor, p, &events));
        // Everything filtered is a hot pixel's event after calibration.
        let masked_ok = f.masked() as usize == events.len() - out.len();
        assert!(masked_ok && f.stats().is_conserved());
        let t_end = events[0].t.0 + 200_000;
        let after_on_hot = hot
            .stream
            .iter()
            .filter(|l| l.event.t.0 > t_end && injected.contains(&(l.event.x, l.event.y)))
            .count();
        assert!(
            (f.masked() as usize).abs_diff(after_on_hot) <= 1,
            "{} masked, {after_on_hot} hot-pixel events after calibration",
            f.masked()
        );
    }
}

#[test]
fn equals_the_reference_on_real_recordings() {
    for name in common::SLICES {
        let events = common::slice(name);
        for p in [
            params(5000, 5, true),
            params(2000, 3, false),
            HotPixelParams::default(),
        ] {
            let mut f = HotPixel::new(SensorSize::DAVIS240, p).unwrap();
            let out = run_to_end(&mut f, &events);
            assert_eq!(
                out,
                reference(SensorSize::DAVIS240, p, &events),
                "{name} {p:?}"
            );
            assert!(f.stats().is_conserved());
        }
    }
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("shapes_rotation");
    StageHarness::new(|| HotPixel::new(SensorSize::DAVIS240, params(20_000, 4, true)).unwrap())
        .cases(24)
        .check_filter(&events[..6000]);
    let (sensor, synth) = common::edges(346, 260, 20, 10);
    StageHarness::new(|| HotPixel::new(sensor, params(5_000, 2, false)).unwrap())
        .cases(24)
        .check_filter(&synth);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn equals_the_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(7, 5).unwrap(), 0..400),
        calibration in 1i64..20_000,
        min_count in 1u32..8,
        pass in any::<bool>(),
    ) {
        let sensor = SensorSize::new(7, 5).unwrap();
        let p = params(calibration, min_count, pass);
        let mut f = HotPixel::new(sensor, p).unwrap();
        prop_assert_eq!(run_to_end(&mut f, &events), reference(sensor, p, &events));
    }

    #[test]
    fn unsorted_and_off_sensor_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..300),
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let f = HotPixel::new(sensor, params(1000, 2, true)).unwrap();
        common::check_off_sensor_input(f, |f| f.outside_sensor(), sensor, &common::raw_events(&raw))?;
    }
}
