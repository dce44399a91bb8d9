//! The Attention Priority Map against two independent references — a from-scratch recomputation
//! of Ω from the buffer after every event, and a plain incremental map whose maximum is found by
//! scanning the whole map — on real recordings, other sensor sizes and generated streams; and the
//! stage contract.

mod common;

use std::collections::VecDeque;

use evstream::event::{Event, SensorSize, Timestamp};
use evstream::filter::apm::{Apm, ApmParams, L_MAX, L_MIN, N_A_MAX, N_A_MIN};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{StageHarness, clustered_events};
use proptest::prelude::*;

fn apm(sensor: SensorSize, l: u16, n_a: u32, omega: f64) -> Apm {
    Apm::new(sensor, ApmParams { l, n_a, omega }).unwrap()
}

/// Paper 002 §IV-C written out plainly: keep the last `n_a` on-sensor events (the incoming one
/// included), rebuild Ω from them with Eq. (1) over the integer pixels of
/// `[u − (l−1)/2, u + (l−1)/2] × [v − (l−1)/2, v + (l−1)/2]` on the sensor, normalise by the
/// maximum, test the incoming event against ω. Returns the decisions and, after each event, the
/// maximum of Ω.
fn from_scratch(sensor: SensorSize, p: ApmParams, events: &[Event]) -> (Vec<bool>, Vec<u32>) {
    let (w, h) = (i64::from(sensor.width()), i64::from(sensor.height()));
    let half = (f64::from(p.l) - 1.0) / 2.0;
    let mut buffer: VecDeque<(i64, i64)> = VecDeque::new();
    let (mut keep, mut maxima) = (Vec::new(), Vec::new());
    for e in events {
        let (u, v) = (i64::from(e.x), i64::from(e.y));
        if u >= w || v >= h {
            keep.push(false);
            maxima.push(maxima.last().copied().unwrap_or(0));
            continue;
        }
        buffer.push_back((u, v));
        if buffer.len() > p.n_a as usize {
            buffer.pop_front();
        }
        let mut map = vec![vec![0i64; w as usize]; h as usize];
        for &(bu, bv) in &buffer {
            for j in 0..h {
                for i in 0..w {
                    let (fi, fj) = (i as f64, j as f64);
                    let inside = fi >= bu as f64 - half
                        && fi <= bu as f64 + half
                        && fj >= bv as f64 - half
                        && fj <= bv as f64 + half;
                    if inside {
                        let d = (i - bu).abs() + (j - bv).abs();
                        map[j as usize][i as usize] += i64::from(p.l) - d + 1;
                    }
                }
            }
        }
        let max = map.iter().flatten().copied().max().unwrap();
        let normalised = map[v as usize][u as usize] as f64 / max as f64;
        keep.push(normalised >= p.omega);
        maxima.push(max as u32);
    }
    (keep, maxima)
}

/// A plain incremental map (no histogram): add the incoming window, subtract the evicted one,
/// scan the whole map for its maximum after every event.
struct Scanning {
    sensor: SensorSize,
    p: ApmParams,
    map: Vec<u32>,
    buffer: VecDeque<(u16, u16)>,
}

impl Scanning {
    fn new(sensor: SensorSize, p: ApmParams) -> Self {
        Scanning {
            sensor,
            p,
            map: vec![0; sensor.pixel_count()],
            buffer: VecDeque::new(),
        }
    }

    fn window(&mut self, x: u16, y: u16, sign: i64) {
        let r = i64::from((self.p.l - 1) / 2);
        for dy in -r..=r {
            for dx in -r..=r {
                let (i, j) = (i64::from(x) + dx, i64::from(y) + dy);
                if i >= 0 && j >= 0 && self.sensor.contains(i as u16, j as u16) {
                    let k = self.sensor.index(i as u16, j as u16);
                    let w = i64::from(self.p.l) - dx.abs() - dy.abs() + 1;
                    self.map[k] = (i64::from(self.map[k]) + sign * w) as u32;
                }
            }
        }
    }

    fn step(&mut self, e: &Event) -> Option<(bool, u32)> {
        if !self.sensor.contains(e.x, e.y) {
            return None;
        }
        if self.buffer.len() == self.p.n_a as usize {
            let (ox, oy) = self.buffer.pop_front().unwrap();
            self.window(ox, oy, -1);
        }
        self.buffer.push_back((e.x, e.y));
        self.window(e.x, e.y, 1);
        let max = *self.map.iter().max().unwrap();
        let own = self.map[self.sensor.index(e.x, e.y)];
        Some((f64::from(own) >= self.p.omega * f64::from(max), max))
    }
}

/// Runs the stage one event at a time and checks decision and maximum against the scratch
/// reference after every event.
fn assert_matches_from_scratch(sensor: SensorSize, p: ApmParams, events: &[Event]) {
    let (keep, maxima) = from_scratch(sensor, p, events);
    let mut stage = Apm::new(sensor, p).unwrap();
    let mut out = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let before = out.len();
        stage.process(std::slice::from_ref(e), &mut out);
        assert_eq!(out.len() > before, keep[i], "decision at event {i} ({p:?})");
        assert_eq!(
            stage.max_omega(),
            maxima[i],
            "max Ω after event {i} ({p:?})"
        );
    }
}

#[test]
fn matches_the_from_scratch_reference_on_small_sensors() {
    for (w, h, seed, l, n_a, omega) in [
        (31, 17, 1, 5, 50, 0.5),
        (31, 17, 2, 6, 60, 0.3),
        (12, 40, 3, 15, 50, 0.8),
        (8, 8, 4, 40, 50, 0.5),
        (45, 3, 5, 7, 77, 1.0),
        (20, 20, 6, 9, 50, 0.0),
    ] {
        let (sensor, events) = common::edges(w, h, 8, seed);
        let events = &events[..events.len().min(700)];
        assert!(events.len() > 200, "{w}x{h}: {}", events.len());
        assert_matches_from_scratch(sensor, ApmParams { l, n_a, omega }, events);
    }
}

#[test]
fn map_and_maximum_match_a_scanning_reference_on_real_recordings() {
    let cases = [(7, 250, 0.5), (5, 50, 0.3), (40, 500, 0.7), (16, 137, 0.2)];
    for (k, name) in common::SLICES.into_iter().enumerate() {
        let events = common::slice(name);
        for (l, n_a, omega) in [cases[k], cases[(k + 1) % 4]] {
            let p = ApmParams { l, n_a, omega };
            let mut stage = Apm::new(SensorSize::DAVIS240, p).unwrap();
            let mut reference = Scanning::new(SensorSize::DAVIS240, p);
            let mut out = Vec::new();
            // The scanning reference costs a full map pass per event: the first 900 events
            // fill the buffer and cycle it (n_a ≤ 500).
            for (i, e) in events.iter().enumerate().take(900) {
                let before = out.len();
                stage.process(std::slice::from_ref(e), &mut out);
                let (keep, max) = reference.step(e).unwrap();
                assert_eq!(out.len() > before, keep, "{name} {p:?} event {i}");
                assert_eq!(stage.max_omega(), max, "{name} {p:?} event {i}");
            }
            let map = stage.omega_map();
            assert_eq!(map, reference.map, "{name} {p:?}");
        }
    }
}

#[test]
fn matches_the_scanning_reference_over_a_whole_recording() {
    // The events of shapes_rotation in its bottom-left quarter, on a 120×90 sensor (so that the
    // reference's full scan per event stays fast): every decision and the final map.
    let events: Vec<Event> = common::slice("shapes_rotation")
        .into_iter()
        .filter(|e| e.x < 120 && e.y >= 90)
        .map(|e| Event { y: e.y - 90, ..e })
        .collect();
    let sensor = SensorSize::new(120, 90).unwrap();
    let p = ApmParams {
        l: 11,
        n_a: 300,
        omega: 0.45,
    };
    let mut stage = Apm::new(sensor, p).unwrap();
    let mut reference = Scanning::new(sensor, p);
    let out = run_to_end(&mut stage, &events);
    let expected: Vec<Event> = events
        .iter()
        .filter(|e| reference.step(e).unwrap().0)
        .copied()
        .collect();
    assert!(events.len() > 6000);
    assert_eq!(out, expected);
    let map = stage.omega_map();
    assert_eq!(map, reference.map);
}

#[test]
fn passes_the_stage_harness_on_real_and_synthetic_streams() {
    let events = common::slice("dynamic_rotation");
    StageHarness::new(|| apm(SensorSize::DAVIS240, 7, 250, 0.5))
        .cases(12)
        .check_filter(&events[..5000]);
    let (sensor, synth) = common::edges(346, 260, 4, 11);
    StageHarness::new(|| apm(sensor, 15, 100, 0.4))
        .cases(12)
        .check_filter(&synth[..synth.len().min(6000)]);
}

#[test]
fn the_filtered_fraction_follows_omega() {
    // Not a tuned number: a monotonicity check. Raising ω can only drop more events (the map
    // does not depend on the decisions).
    let events = common::slice("boxes_rotation");
    let mut last = usize::MAX;
    for omega in [0.0, 0.2, 0.4, 0.6, 0.8, 1.0] {
        let mut a = apm(SensorSize::DAVIS240, 7, 250, omega);
        let out = run_to_end(&mut a, &events);
        assert!(out.len() <= last, "ω = {omega}");
        if omega == 0.0 {
            assert_eq!(out.len(), events.len());
        }
        last = out.len();
    }
    assert!(last > 0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn equals_the_from_scratch_reference_on_generated_streams(
        events in clustered_events(SensorSize::new(23, 11).unwrap(), 0..260),
        l in L_MIN..=L_MAX,
        n_a in prop_oneof![Just(N_A_MIN), N_A_MIN..120],
        omega in prop_oneof![Just(0.0), Just(1.0), 0.0f64..=1.0],
    ) {
        assert_matches_from_scratch(SensorSize::new(23, 11).unwrap(), ApmParams { l, n_a, omega }, &events);
    }

    #[test]
    fn contract_holds_on_generated_streams(
        events in clustered_events(SensorSize::new(9, 7).unwrap(), 0..300),
        l in L_MIN..=12,
    ) {
        let sensor = SensorSize::new(9, 7).unwrap();
        StageHarness::new(|| apm(sensor, l, N_A_MIN, 0.5)).cases(8).check_filter(&events);
    }

    #[test]
    fn any_input_never_panics_and_is_counted(
        raw in proptest::collection::vec((any::<i64>(), 0u16..40, 0u16..40, any::<bool>()), 0..400),
        n_a in N_A_MIN..=N_A_MAX,
    ) {
        let sensor = SensorSize::new(30, 30).unwrap();
        let events: Vec<Event> = raw.iter().map(|&(t, x, y, p)| Event::new(Timestamp(t), x, y, p)).collect();
        let mut a = apm(sensor, L_MAX, n_a, 0.5);
        let out = run_to_end(&mut a, &events);
        let outside = events.iter().filter(|e| !sensor.contains(e.x, e.y)).count() as u64;
        prop_assert_eq!(a.outside_sensor(), outside);
        prop_assert!(a.stats().is_conserved());
        prop_assert!(out.iter().all(|e| sensor.contains(e.x, e.y)));
        prop_assert_eq!(a.buffered_len() as u64, (events.len() as u64 - outside).min(u64::from(n_a)));
    }
}
