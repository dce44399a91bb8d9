//! Runtime costs.
//!
//! - `queue_hop/<impl>/<packet>`: one hop between two threads, ns per event, for packets of 4096
//!   and 64 events: evstream's queue under each policy (capacity large enough that nothing is
//!   dropped, so the policies' bookkeeping is what differs), crossbeam-channel's bounded channel
//!   and rtrb's SPSC ring carrying the same `Vec<Event>` packets.
//! - `three_stages/<host>`: BAF → BAF → ON-filter over the bundled recording repeated to 2 M
//!   events, on three threads joined by `Block` queues versus the same stages in one thread.
//!   (Their latency percentiles are printed by `examples/pipeline_latency.rs`.)
//! - `batcher/<mode>`: the adaptive batcher's own cost per event (`examples/asap_overload.rs`
//!   measures what it achieves under overload).

mod common;

use std::thread;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::runtime::{
    Backpressure, BatchMode, Batcher, Discard, Message, Packet, Pipeline, QueueConfig, Thinning,
    queue, run_inline,
};
use evstream::stage::{Stage, filter_fn};

const EVENTS: usize = 1 << 20;

fn packets(events: &[Event], size: usize) -> Vec<Vec<Event>> {
    events.chunks(size).map(<[Event]>::to_vec).collect()
}

fn hop_evstream(policy: Backpressure, packets: Vec<Vec<Event>>) -> usize {
    let (tx, rx) = queue::<Event>("hop", QueueConfig::new(policy, 1 << 16));
    let producer = thread::spawn(move || {
        for p in packets {
            tx.send(p).unwrap();
        }
    });
    let mut n = 0;
    while let Some(m) = rx.recv() {
        if let Message::Data(p) = m {
            n += p.items.len();
        }
    }
    producer.join().unwrap();
    n
}

fn hop_crossbeam(packets: Vec<Vec<Event>>, bound: usize) -> usize {
    let (tx, rx) = crossbeam_channel::bounded::<Vec<Event>>(bound);
    let producer = thread::spawn(move || {
        for p in packets {
            tx.send(p).unwrap();
        }
    });
    let n = rx.iter().map(|p| p.len()).sum();
    producer.join().unwrap();
    n
}

fn hop_rtrb(packets: Vec<Vec<Event>>, bound: usize) -> usize {
    let (mut tx, mut rx) = rtrb::RingBuffer::<Vec<Event>>::new(bound);
    let total: usize = packets.iter().map(Vec::len).sum();
    let producer = thread::spawn(move || {
        for mut p in packets {
            loop {
                match tx.push(p) {
                    Ok(()) => break,
                    Err(rtrb::PushError::Full(back)) => {
                        p = back;
                        thread::yield_now();
                    }
                }
            }
        }
    });
    let mut n = 0;
    while n < total {
        match rx.pop() {
            Ok(p) => n += p.len(),
            Err(_) => thread::yield_now(),
        }
    }
    producer.join().unwrap();
    n
}

fn queue_hop(c: &mut Criterion) {
    let events = common::repeated(&common::bundled("shapes_rotation"), EVENTS);
    let mut group = c.benchmark_group("queue_hop");
    group.sample_size(20);
    group.throughput(Throughput::Elements(events.len() as u64));
    for size in [4096usize, 64] {
        let bound = (1 << 16) / size;
        let policies = [
            ("block", Backpressure::Block),
            ("drop_newest", Backpressure::DropNewest),
            ("drop_oldest", Backpressure::DropOldest),
            ("thin", Backpressure::Thin(Thinning::EveryKth { k: 2 })),
        ];
        for (name, policy) in policies {
            group.bench_function(format!("evstream_{name}/{size}"), |b| {
                b.iter_batched(
                    || packets(&events, size),
                    |p| hop_evstream(policy, p),
                    criterion::BatchSize::LargeInput,
                )
            });
        }
        group.bench_function(format!("crossbeam/{size}"), |b| {
            b.iter_batched(
                || packets(&events, size),
                |p| hop_crossbeam(p, bound),
                criterion::BatchSize::LargeInput,
            )
        });
        group.bench_function(format!("rtrb/{size}"), |b| {
            b.iter_batched(
                || packets(&events, size),
                |p| hop_rtrb(p, bound),
                criterion::BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

fn baf() -> BackgroundActivity {
    BackgroundActivity::new(SensorSize::DAVIS240, BafParams::default()).unwrap()
}

fn baf_wide() -> BackgroundActivity {
    BackgroundActivity::new(
        SensorSize::DAVIS240,
        BafParams {
            window: TimeDelta(10_000),
        },
    )
    .unwrap()
}

fn three_stages(c: &mut Criterion) {
    let events = common::repeated(&common::bundled("shapes_rotation"), 2_000_000);
    let mut group = c.benchmark_group("three_stages");
    group.sample_size(10);
    group.throughput(Throughput::Elements(events.len() as u64));
    group.bench_function("threads", |b| {
        b.iter_batched(
            || packets(&events, 4096),
            |packets| {
                let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 1 << 16))
                    .stage("baf", baf())
                    .queue("q1", QueueConfig::new(Backpressure::Block, 1 << 16))
                    .stage("baf_wide", baf_wide())
                    .queue("q2", QueueConfig::new(Backpressure::Block, 1 << 16))
                    .stage("on", filter_fn("on", |e: &Event| e.polarity))
                    .sink(Discard::default())
                    .spawn();
                for p in packets {
                    running.send(p).unwrap();
                }
                running.finish().unwrap().groups[0].packets
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.bench_function("one_thread", |b| {
        b.iter_batched(
            || packets(&events, 4096),
            |packets| {
                let mut stage = baf()
                    .then(baf_wide())
                    .then(filter_fn("on", |e: &Event| e.polarity));
                let mut sink = Discard::default();
                let source = packets.into_iter().map(|p| Ok::<_, ()>(Packet::new(p)));
                run_inline(&mut stage, source, &mut sink).unwrap().items_in
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

/// The batcher's own cost per event: pushing 1 M events in packets of 1024, one every 500 µs of
/// a simulated clock (2 M ev/s), and taking the packets out, through a simulated host whose
/// stage takes 1 µs per delivered event (twice its capacity) and which reports as backlog the
/// packets that arrived while it was busy — so that `auto` and `asap` thin (γ ≈ 0.4 for `auto`),
/// as they do at an overload, instead of measuring only the path that keeps everything.
fn batcher(c: &mut Criterion) {
    let events = common::repeated(&common::bundled("shapes_rotation"), EVENTS);
    let mut group = c.benchmark_group("batcher");
    group.sample_size(20);
    group.throughput(Throughput::Elements(events.len() as u64));
    for mode in ["size:5000", "time:1ms", "asap", "auto"] {
        let parsed: BatchMode = mode.parse().unwrap();
        group.bench_function(mode, |b| {
            b.iter(|| {
                let mut batcher = Batcher::new(parsed);
                let start = std::time::Instant::now();
                let mut host = start;
                let mut kept = 0;
                for (i, p) in events.chunks(1024).enumerate() {
                    let arrival = start + std::time::Duration::from_micros(i as u64 * 500);
                    host = host.max(arrival);
                    let behind = host.saturating_duration_since(arrival).as_micros() as usize;
                    batcher.push(p, arrival, host, behind / 500 * 1024);
                    while let Some(batch) = batcher.next_batch() {
                        kept += batch.items.len();
                        let busy = std::time::Duration::from_micros(batch.items.len() as u64);
                        host += busy;
                        batcher.feedback(busy, batch.items.len());
                    }
                }
                kept
            })
        });
    }
    group.finish();
}

criterion_group!(benches, queue_hop, three_stages, batcher);
criterion_main!(benches);
