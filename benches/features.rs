//! Throughput of the feature stages (`Throughput::Elements` = input events).
//!
//! - `corners/{fa_harris,arc_star}/<slice>`: the detectors on each bundled ECD slice (DAVIS240C)
//!   repeated with shifted timestamps to ≥ 2 M events (`common::repeated`, as
//!   `scripts/check_corners_against_reference.py` builds its timing streams).
//! - `intrusion/scene_346x260`: the whole IM pipeline of paper 002 (Algorithm 1: FA-Harris →
//!   tracking, APM → clustering → centroid tracking, 100 ms reports) on a synthetic episode with
//!   an intruder (`sim::scene`), ≈ 2 s of events.
//! - `intrusion/apm_346x260`: the attention priority map alone (the IM pipeline's parameters) on the same
//!   episode, the APM being the stage every event of Algorithm 1 goes through.
//!
//! Packets of 4096 events; a fresh stage per iteration.

mod common;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use evstream::event::{Event, SensorSize};
use evstream::features::arc_star::{ArcStar, ArcStarParams};
use evstream::features::fa_harris::{FaHarris, FaHarrisParams};
use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::filter::apm::Apm;
use evstream::sim::SceneParams;
use evstream::stage::Stage;

const PACKET: usize = 4096;

fn run<S: Stage<In = Event>>(mut stage: S, events: &[Event], out: &mut Vec<S::Out>) -> usize {
    out.clear();
    for packet in events.chunks(PACKET) {
        stage.process(packet, out);
    }
    stage.flush(out);
    out.len()
}

fn corners(c: &mut Criterion) {
    let mut group = c.benchmark_group("corners");
    group.sample_size(10);
    let sensor = SensorSize::DAVIS240;
    for slice in [
        "shapes_rotation",
        "dynamic_rotation",
        "boxes_rotation",
        "poster_rotation",
    ] {
        let events = common::repeated(&common::bundled(slice), 2_000_000);
        group.throughput(Throughput::Elements(events.len() as u64));
        let mut out = Vec::with_capacity(events.len());
        group.bench_function(format!("fa_harris/{slice}"), |b| {
            b.iter_batched_ref(
                || FaHarris::new(sensor, FaHarrisParams::default()).unwrap(),
                |d| run(&mut *d, &events, &mut out),
                BatchSize::PerIteration,
            )
        });
        group.bench_function(format!("arc_star/{slice}"), |b| {
            b.iter_batched_ref(
                || ArcStar::new(sensor, ArcStarParams::default()).unwrap(),
                |d| run(&mut *d, &events, &mut out),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn intrusion(c: &mut Criterion) {
    let mut group = c.benchmark_group("intrusion");
    group.sample_size(10);
    // `evstream sim scene --seed 1 --duration-ms 2000` (one intruder).
    let episode = SceneParams {
        duration: evstream::event::TimeDelta::from_secs(2),
        ..SceneParams::episode(1)
    }
    .generate();
    let sensor = episode.sensor;
    let events = episode.events;
    group.throughput(Throughput::Elements(events.len() as u64));
    let mut out = Vec::new();
    group.bench_function("scene_346x260", |b| {
        b.iter_batched_ref(
            || IntrusionMonitor::new(sensor, IntrusionParams::default()).unwrap(),
            |m| run(&mut *m, &events, &mut out),
            BatchSize::PerIteration,
        )
    });
    let mut kept = Vec::new();
    group.bench_function("apm_346x260", |b| {
        b.iter_batched_ref(
            || Apm::new(sensor, IntrusionParams::default().apm).unwrap(),
            |m| run(&mut *m, &events, &mut kept),
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, corners, intrusion);
criterion_main!(benches);
