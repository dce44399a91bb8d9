//! Fault and load tests of the runtime: slow stages, overload, panics, source errors, shutdown
//! while full — and the same output whichever way the stages are hosted.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::baf;
use evstream::event::{Event, ImuSample, SensorSize, TimeDelta, Timestamp};
use evstream::runtime::{
    Backpressure, BatchMode, Callback, FeedError, Flow, Message, PacedReplay, Packet, Pipeline,
    QueueConfig, collect, feed, merge_sources, run_inline,
};
use evstream::stage::{Either, Stage, StageStats, filter_fn, run_to_end};
use evstream::testing::PassThrough;

/// Passes events on after sleeping `per_item` for each (a stage of known capacity).
fn slow(per_item: Duration) -> impl Stage<In = Event, Out = Event> + Send + 'static {
    PassThrough::sleeping(per_item)
}

/// Panics once it has seen `after` items.
struct Panicker {
    after: u64,
    stats: StageStats,
}

impl Stage for Panicker {
    type In = Event;
    type Out = Event;
    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        self.stats.items_in += input.len() as u64;
        if self.stats.items_in >= self.after {
            panic!("boom at {}", self.stats.items_in);
        }
        out.extend_from_slice(input);
        self.stats.items_out += input.len() as u64;
    }
    fn stats(&self) -> StageStats {
        self.stats
    }
}

/// `n` events one microsecond apart, walking across a 64×64 sensor.
fn stream(n: usize) -> Vec<Event> {
    (0..n)
        .map(|i| {
            Event::new(
                Timestamp(1_000_000 + i as i64),
                (i % 64) as u16,
                ((i / 64) % 64) as u16,
                i % 3 == 0,
            )
        })
        .collect()
}

#[test]
fn block_under_a_slow_stage_loses_nothing_and_stays_within_capacity() {
    let input = stream(20_000);
    let (sink, collected) = collect();
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 1_000))
        .stage("slow", slow(Duration::from_micros(2)))
        .sink(sink)
        .spawn();
    for packet in input.chunks(100) {
        running.send(packet.to_vec()).unwrap();
    }
    let report = running.finish().unwrap();
    assert_eq!(collected.items(), input);
    assert!(collected.gaps().is_empty());
    let q = &report.queues[0];
    assert_eq!(
        (q.counts.accepted, q.counts.delivered, q.counts.dropped),
        (20_000, 20_000, 0)
    );
    assert!(
        q.counts.high_water <= 1_000,
        "queue grew to {}",
        q.counts.high_water
    );
}

#[test]
fn drop_oldest_at_tenfold_overload_keeps_latency_bounded_and_counts_exact() {
    // The stage takes 10 µs per event (≈ 100 k ev/s); the replay delivers 1 M ev/s.
    let input = stream(300_000);
    let packets: Vec<Result<Vec<Event>, ()>> = input.chunks(500).map(|c| Ok(c.to_vec())).collect();
    let gaps_seen = Arc::new(AtomicU64::new(0));
    let items_seen = Arc::new(AtomicU64::new(0));
    struct Counting(Arc<AtomicU64>, Arc<AtomicU64>);
    impl evstream::runtime::PacketSink<Event> for Counting {
        fn packet(&mut self, items: &[Event]) -> Flow {
            self.1.fetch_add(items.len() as u64, Ordering::Relaxed);
            Flow::Continue
        }
        fn gap(&mut self, gap: &evstream::runtime::Gap) -> Flow {
            self.0.fetch_add(gap.lost, Ordering::Relaxed);
            Flow::Continue
        }
    }
    let capacity = 2_000;
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::DropOldest, capacity))
        .stage("slow", slow(Duration::from_micros(10)))
        .sink(Counting(Arc::clone(&gaps_seen), Arc::clone(&items_seen)))
        .spawn();
    let replay = PacedReplay::new(packets.into_iter(), Some(1.0));
    let fed = feed(replay, running.sender()).unwrap();
    assert_eq!(fed.items, 300_000);
    let report = running.finish().unwrap();
    let q = &report.queues[0];
    let stage = &report.groups[0].stages[0].1;
    // Every event is accounted for, exactly.
    assert_eq!(q.counts.accepted, 300_000);
    assert_eq!(q.counts.accepted, q.counts.delivered + q.counts.dropped);
    assert_eq!(stage.items_in, q.counts.delivered);
    assert_eq!(items_seen.load(Ordering::Relaxed), stage.items_out);
    assert_eq!(gaps_seen.load(Ordering::Relaxed), q.counts.dropped);
    assert!(
        q.counts.dropped > 200_000,
        "a tenfold overload must shed most events: {q:?}"
    );
    // Latency is bounded by what the queue can hold, not by the stream's length (0.3 s): the
    // queue plus one replay slice, at the stage's measured speed, with room for scheduling.
    let per_event = report.groups[0].busy.as_secs_f64() / stage.items_in as f64;
    let bound_us = ((capacity + 1_000) as f64 * per_event * 2.0 + 0.05) * 1e6;
    assert!(
        report.latency.p99_us < bound_us,
        "p99 {} µs above the bound {bound_us} µs",
        report.latency.p99_us
    );
}

#[test]
fn a_panicking_stage_surfaces_as_an_error_with_the_stats_so_far() {
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 500))
        .stage(
            "fragile",
            Panicker {
                after: 5_000,
                stats: StageStats::default(),
            },
        )
        .queue("mid", QueueConfig::new(Backpressure::Block, 500))
        .stage("after", filter_fn("all", |_: &Event| true))
        .sink(Callback(|_: &[Event]| Flow::Continue))
        .spawn();
    let mut sent = 0;
    for packet in stream(50_000).chunks(100) {
        if running.send(packet.to_vec()).is_err() {
            break; // the pipeline is gone: the host learns it at once
        }
        sent += packet.len();
    }
    assert!(
        sent < 50_000,
        "sends must fail once the pipeline has stopped"
    );
    let err = running.finish().unwrap_err();
    assert_eq!(err.group, "fragile");
    assert!(err.message.contains("boom"), "{}", err.message);
    assert!(err.to_string().contains("stage group `fragile` panicked"));
    let fragile = &err.report.groups[0];
    assert_eq!(fragile.stages[0].1.items_in, 5_000);
    // Downstream saw at most what the fragile stage passed on before it failed (the cancel may
    // drop some of it from the queue between them, and counts it).
    let downstream = err.report.groups[1]
        .stages
        .first()
        .map_or(0, |s| s.1.items_in);
    assert!(downstream <= 4_900, "{downstream}");
    let mid = &err.report.queues[1];
    assert_eq!(
        mid.counts.accepted,
        mid.counts.delivered + mid.counts.dropped
    );
}

#[test]
fn a_source_error_mid_stream_delivers_everything_before_it() {
    let input = stream(10_000);
    let mut source: Vec<Result<Packet<Event>, &str>> = input
        .chunks(1_000)
        .map(|c| Ok(Packet::new(c.to_vec())))
        .collect();
    source.insert(7, Err("disk read failed"));
    let (sink, collected) = collect();
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 4_096))
        .stage("copy", filter_fn("copy", |_: &Event| true))
        .sink(sink)
        .spawn();
    match feed(source, running.sender()) {
        Err(FeedError::Source(e, report)) => {
            assert_eq!(e, "disk read failed");
            assert_eq!(report.items, 7_000);
        }
        other => panic!("expected the source error, got {other:?}"),
    }
    running.finish().unwrap();
    assert_eq!(collected.items(), input[..7_000]);
}

#[test]
fn shutdown_while_full_wakes_the_blocked_producer_and_joins_every_thread() {
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 100))
        .stage("slow", slow(Duration::from_micros(500)))
        .sink(Callback(|_: &[Event]| Flow::Continue))
        .spawn();
    let sender = running.sender();
    let producer = std::thread::spawn(move || {
        let mut accepted = 0;
        for packet in stream(100_000).chunks(100) {
            if sender.send(packet.to_vec()).is_err() {
                return accepted;
            }
            accepted += packet.len();
        }
        accepted
    });
    std::thread::sleep(Duration::from_millis(50));
    let started = Instant::now();
    let report = running.cancel();
    let accepted = producer.join().unwrap();
    assert!(accepted < 100_000);
    let q = &report.queues[0];
    assert_eq!(q.counts.accepted, q.counts.delivered + q.counts.dropped);
    // The cancel returned after at most the stage's current packet (50 ms), not the stream's 50 s.
    assert!(started.elapsed() < Duration::from_secs(10));
}

#[test]
fn dropping_a_running_pipeline_stops_it() {
    let (sink, collected) = collect::<Event>();
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 100))
        .stage("slow", slow(Duration::from_micros(100)))
        .sink(sink)
        .spawn();
    let sender = running.sender();
    sender.send(stream(50)).unwrap();
    drop(running);
    assert!(sender.send(stream(10)).is_err(), "input closed after drop");
    assert!(collected.items().len() <= 50);
}

#[test]
fn a_sink_can_stop_the_pipeline() {
    let mut seen = 0;
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 1_000))
        .stage("copy", filter_fn("copy", |_: &Event| true))
        .sink(Callback(move |items: &[Event]| {
            seen += items.len();
            if seen >= 3_000 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        }))
        .spawn();
    let mut failed = false;
    for packet in stream(100_000).chunks(500) {
        if running.send(packet.to_vec()).is_err() {
            failed = true;
            break;
        }
    }
    assert!(failed);
    let report = running.finish().unwrap();
    assert!(report.stopped_by_sink);
}

#[test]
fn threads_tokio_and_inline_give_exactly_the_stage_alone_output() {
    let events = common::slice("boxes_rotation");
    let expected = run_to_end(
        &mut baf(SensorSize::DAVIS240, 2000).then(filter_fn("on", |e: &Event| e.polarity)),
        &events,
    );

    // Two groups on two threads, a small queue between them so that packets get split.
    let (sink, collected) = collect();
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 777))
        .stage("baf", baf(SensorSize::DAVIS240, 2000))
        .queue("mid", QueueConfig::new(Backpressure::Block, 333))
        .stage("on", filter_fn("on", |e: &Event| e.polarity))
        .sink(sink)
        .spawn();
    for packet in events.chunks(1_000) {
        running.send(packet.to_vec()).unwrap();
    }
    let report = running.finish().unwrap();
    assert_eq!(collected.items(), expected);
    assert_eq!(report.groups[0].stages[0].0, "baf");
    assert_eq!(
        report.groups[1].stages[0].1.items_out,
        expected.len() as u64
    );

    // The same graph on tokio, fed through a futures Sink and read through a Stream.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .build()
        .unwrap();
    let tokio_out: Vec<Event> = rt.block_on(async {
        use futures::{SinkExt, StreamExt};
        let mut running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 777))
            .stage("baf", baf(SensorSize::DAVIS240, 2000))
            .queue("mid", QueueConfig::new(Backpressure::Block, 333))
            .stage("on", filter_fn("on", |e: &Event| e.polarity))
            .output("out", QueueConfig::new(Backpressure::Block, 500))
            .spawn_on(&tokio::runtime::Handle::current());
        let mut input = running.take_input().unwrap();
        let mut output = running.take_output().unwrap();
        let chunks: Vec<Vec<Event>> = events.chunks(1_000).map(<[Event]>::to_vec).collect();
        let producer = tokio::spawn(async move {
            for c in chunks {
                input.send(c).await.unwrap();
            }
            input.close().await.unwrap();
        });
        let mut out = Vec::new();
        while let Some(m) = output.next().await {
            if let Message::Data(p) = m {
                out.extend(p.items);
            }
        }
        producer.await.unwrap();
        running.finish().await.unwrap();
        out
    });
    assert_eq!(tokio_out, expected);

    // One thread, no queue.
    let (mut sink, collected) = collect();
    let mut stage = baf(SensorSize::DAVIS240, 2000).then(filter_fn("on", |e: &Event| e.polarity));
    let source = events
        .chunks(1_000)
        .map(|c| Ok::<_, ()>(Packet::new(c.to_vec())));
    let inline = run_inline(&mut stage, source, &mut sink).unwrap();
    assert_eq!(collected.items(), expected);
    assert_eq!(inline.items_in, events.len() as u64);
    assert_eq!(inline.stages.len(), 2);
}

#[test]
fn a_tokio_hosted_stage_panic_is_an_error_not_an_abort() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let result = rt.block_on(async {
        use futures::SinkExt;
        let mut running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 500))
            .stage(
                "fragile",
                Panicker {
                    after: 300,
                    stats: StageStats::default(),
                },
            )
            .sink(Callback(|_: &[Event]| Flow::Continue))
            .spawn_on(&tokio::runtime::Handle::current());
        let mut input = running.take_input().unwrap();
        for packet in stream(5_000).chunks(100) {
            if input.send(packet.to_vec()).await.is_err() {
                break;
            }
        }
        drop(input);
        running.finish().await
    });
    let err = result.unwrap_err();
    assert_eq!(err.group, "fragile");
}

#[test]
fn imu_and_events_merge_by_time_for_stages_that_take_both() {
    let events = stream(5_000);
    let imu: Vec<ImuSample> = (0..6)
        .map(|i| {
            ImuSample::new(
                Timestamp(1_000_000 + i * 1_000),
                Default::default(),
                Default::default(),
            )
        })
        .collect();
    let event_packets = events.chunks(700).map(|c| Ok::<_, ()>(c.to_vec()));
    let imu_packets = imu.chunks(2).map(|c| Ok::<_, ()>(c.to_vec()));
    let merged: Vec<Either<ImuSample, Event>> = merge_sources(imu_packets, event_packets)
        .flat_map(Result::unwrap)
        .collect();
    assert_eq!(merged.len(), 5_006);
    use evstream::event::Timed;
    assert!(merged.windows(2).all(|w| w[0].time() <= w[1].time()));
    // At equal times the IMU (first source) comes first.
    let first_event_at_1ms = merged
        .iter()
        .position(|m| matches!(m, Either::Right(e) if e.t == Timestamp(1_001_000)))
        .unwrap();
    assert!(
        matches!(merged[first_event_at_1ms - 1], Either::Left(s) if s.t == Timestamp(1_001_000))
    );
}

#[test]
fn a_merge_source_error_delivers_what_came_before() {
    let events = vec![Ok(stream(10)), Err("boom")];
    let imu = vec![Ok(vec![ImuSample::new(
        Timestamp(0),
        Default::default(),
        Default::default(),
    )])];
    let mut out = Vec::new();
    let mut error = None;
    for r in merge_sources(imu.into_iter(), events.into_iter()) {
        match r {
            Ok(p) => out.extend(p),
            Err(e) => error = Some(e),
        }
    }
    assert_eq!(error, Some("boom"));
    assert_eq!(out.len(), 11);
}

#[test]
fn paced_replay_keeps_order_and_never_runs_ahead_of_the_clock() {
    let events = stream(50_000); // 50 ms of event time at 1 M ev/s
    let packets = events.chunks(4_096).map(|c| Ok::<_, ()>(c.to_vec()));
    let started = Instant::now();
    let replayed: Vec<Packet<Event>> = PacedReplay::new(packets, Some(2.0))
        .slice(TimeDelta::from_millis(2))
        .map(Result::unwrap)
        .collect();
    // At 2× speed, 50 ms of events cannot be released in less than 25 ms.
    assert!(started.elapsed() >= Duration::from_millis(24));
    let flat: Vec<Event> = replayed.iter().flat_map(|p| p.items.clone()).collect();
    assert_eq!(flat, events);
    assert!(replayed.windows(2).all(|w| w[0].born <= w[1].born));
    assert!(
        replayed
            .iter()
            .all(|p| p.items.last().unwrap().t - p.items[0].t < TimeDelta::from_millis(2))
    );
}

#[test]
fn each_packet_a_push_completes_reaches_the_sink_before_the_next_one_runs() {
    // One push of 1 000 events through a SIZE(100) batcher completes ten packets at once; the
    // sink must see each packet's output before the stage starts on the next, so that the
    // first packet's events are not held back while the others run.
    let log = Arc::new(std::sync::Mutex::new(Vec::<&'static str>::new()));
    let (stage_log, sink_log) = (Arc::clone(&log), Arc::clone(&log));
    let stage = PassThrough::new("tap", move |_: &[Event]| {
        stage_log.lock().unwrap().push("run");
    });
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 10_000))
        .batched_stage("batched", BatchMode::Size(100), stage)
        .sink(Callback(move |items: &[Event]| {
            assert!(!items.is_empty());
            sink_log.lock().unwrap().push("sink");
            Flow::Continue
        }))
        .spawn();
    running.send(stream(1_000)).unwrap();
    let report = running.finish().unwrap();
    assert_eq!(report.groups[0].batcher.as_ref().unwrap().packets, 10);
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 20, "{log:?}");
    for pair in log.chunks(2) {
        assert_eq!(pair, ["run", "sink"], "{log:?}");
    }
}
