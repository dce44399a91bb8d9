//! The feature stages and the IM pipeline (paper 002): the stage contract on real and
//! synthetic input, and end-to-end behaviour on synthetic episodes.

mod common;

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::features::arc_star::{ArcStar, ArcStarParams};
use evstream::features::cluster::{ClusterFilter, ClusterParams};
use evstream::features::fa_harris::{FaHarris, FaHarrisParams};
use evstream::features::intrusion::{IntrusionFilter, IntrusionMonitor, IntrusionParams};
use evstream::features::tracker::{FeatureTracker, TrackerFilter, TrackerParams};
use evstream::filter::apm::{Apm, ApmParams};
use evstream::metrics::detection::evaluate;
use evstream::sim::SceneParams;
use evstream::stage::{Stage, run_to_end};
use evstream::testing::StageHarness;

/// A short real stream: the shapes slice, events 0..6000, plus a shifted copy (so that the
/// 50 ms filter lets events through on the second pass).
fn real() -> Vec<Event> {
    let base = common::slice("shapes_rotation");
    let base = &base[..6000];
    let span = base.last().unwrap().t - base[0].t + TimeDelta::from_millis(60);
    let mut v = base.to_vec();
    v.extend(base.iter().map(|e| Event {
        t: e.t + span,
        ..*e
    }));
    v
}

fn scene(seed: u64, intruders: usize, ms: i64) -> evstream::sim::Episode {
    SceneParams {
        sensor: SensorSize::DAVIS240,
        duration: TimeDelta::from_millis(ms),
        intruder_height: 42.0,
        step: TimeDelta::from_micros(1000),
        ..SceneParams::new(seed, intruders)
    }
    .generate()
}

#[test]
fn corner_detectors_keep_the_contract_on_real_events() {
    let input = real();
    let sensor = SensorSize::DAVIS240;
    StageHarness::new(|| FaHarris::new(sensor, FaHarrisParams::default()).unwrap())
        .cases(8)
        .check_filter(&input);
    StageHarness::new(|| ArcStar::new(sensor, ArcStarParams::default()).unwrap())
        .cases(8)
        .check_filter(&input);
    let corners = run_to_end(
        &mut ArcStar::new(sensor, ArcStarParams::default()).unwrap(),
        &input,
    );
    assert!(!corners.is_empty());
}

#[test]
fn corner_detectors_work_on_unusual_sensor_sizes() {
    for (w, h) in [(9, 9), (31, 7), (97, 61), (8, 300)] {
        let (sensor, events) = common::edges(w, h, 200, 3);
        let events: Vec<Event> = events
            .into_iter()
            .map(|e| Event {
                t: e.t + TimeDelta::from_millis(60),
                ..e
            })
            .collect();
        let fa = run_to_end(
            &mut FaHarris::new(sensor, FaHarrisParams::default()).unwrap(),
            &events,
        );
        let arc = run_to_end(
            &mut ArcStar::new(sensor, ArcStarParams::default()).unwrap(),
            &events,
        );
        for c in fa.iter().chain(&arc) {
            assert!(
                c.x >= 4 && c.x < w - 4 && c.y >= 4 && c.y < h - 4,
                "{w}x{h}: {c:?}"
            );
        }
        if w < 9 || h < 9 {
            assert!(fa.is_empty() && arc.is_empty());
        }
    }
}

#[test]
fn tracking_apm_and_clustering_keep_the_contract() {
    let ep = scene(3, 1, 300);
    let sensor = ep.sensor;
    let corners = run_to_end(
        &mut ArcStar::new(sensor, ArcStarParams::default()).unwrap(),
        &ep.events,
    );
    assert!(corners.len() > 50, "{}", corners.len());
    StageHarness::new(|| FeatureTracker::new(sensor, TrackerParams::default()).unwrap())
        .cases(8)
        .check(&corners);
    StageHarness::new(|| TrackerFilter::new(sensor, TrackerParams::default()).unwrap())
        .cases(8)
        .check_filter(&corners);
    let slice = &ep.events[..ep.events.len().min(40_000)];
    StageHarness::new(|| Apm::new(sensor, ApmParams::default()).unwrap())
        .cases(4)
        .check_filter(slice);
    StageHarness::new(|| ClusterFilter::new(ClusterParams::default(), 10).unwrap())
        .cases(4)
        .check_filter(&slice[..slice.len().min(15_000)]);
}

#[test]
fn the_im_pipeline_keeps_the_contract() {
    let ep = scene(5, 1, 250);
    let sensor = ep.sensor;
    let input = &ep.events[..ep.events.len().min(60_000)];
    StageHarness::new(|| IntrusionMonitor::new(sensor, IntrusionParams::default()).unwrap())
        .cases(4)
        .max_packets(8)
        .check(input);
    StageHarness::new(|| IntrusionFilter::new(sensor, IntrusionParams::default()).unwrap())
        .cases(4)
        .max_packets(8)
        .check_filter(input);
}

#[test]
fn reports_come_every_period_and_find_the_intruder() {
    let with = scene(7, 1, 1200);
    let mut im = IntrusionMonitor::new(with.sensor, IntrusionParams::default()).unwrap();
    let reports = run_to_end(&mut im, &with.events);
    // One report time per 100 ms from the first window to the last.
    let mut times: Vec<i64> = reports.iter().map(|d| d.t.0).collect();
    times.dedup();
    assert!(
        times.windows(2).all(|w| w[1] - w[0] == 100_000),
        "{times:?}"
    );
    assert_eq!(times.first(), Some(&100_000));
    let c = evaluate(&with.labels, &reports, 30.0);
    assert!(c.tp > 0, "{c:?}");
    // Without an intruder, hardly any report.
    let without = scene(7, 0, 1200);
    let mut im = IntrusionMonitor::new(without.sensor, IntrusionParams::default()).unwrap();
    let reports = run_to_end(&mut im, &without.events);
    let c0 = evaluate(&without.labels, &reports, 30.0);
    assert!(c0.tn >= 8 && c0.fp <= 3, "{c0:?}");
    let counts = im.counts();
    assert!(counts.corners > 0 && counts.attended > 0 && counts.attended < counts.events);
}

#[test]
fn a_filter_passes_through_stats_and_names() {
    let ep = scene(9, 1, 200);
    let mut f = IntrusionFilter::new(ep.sensor, IntrusionParams::default()).unwrap();
    let kept = run_to_end(&mut f, &ep.events);
    let s = f.stats();
    assert_eq!(s.items_in, ep.events.len() as u64);
    assert_eq!(s.items_out, kept.len() as u64);
    assert!(s.is_conserved());
    assert_eq!(f.name(), "intrusion");
    let mut d = Vec::new();
    f.take_detections(&mut d);
    assert_eq!(d.first().map(|d| d.t.0), Some(100_000));
}
