//! The adaptive batcher in a pipeline: order, exact accounting of thinning, exact TIME/SIZE
//! boundaries, and — with thinning off — output identical to no batcher at all.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::baf;
use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::runtime::{
    AsapParams, Backpressure, BatchMode, ControllerParams, Gap, Pipeline, PipelineReport,
    QueueConfig, collect,
};
use evstream::stage::{Stage, run_to_end};
use evstream::testing::{PassThrough, clustered_events};
use proptest::prelude::*;

/// Size and time span of every packet a [`recorder`] was given.
type Packets = Arc<Mutex<Vec<(usize, TimeDelta)>>>;

/// A pass-through that records the size and time span of every packet it is given.
fn recorder() -> (
    impl Stage<In = Event, Out = Event> + Send + 'static,
    Packets,
) {
    let packets = Packets::default();
    let seen = Arc::clone(&packets);
    let stage = PassThrough::new("recorder", move |input: &[Event]| {
        if let (Some(f), Some(l)) = (input.first(), input.last()) {
            seen.lock().unwrap().push((input.len(), l.t - f.t));
        }
    });
    (stage, packets)
}

/// Runs `events` (cut into `chunk`-sized packets) through a batched `stage` and returns the
/// output, the gaps and the report.
fn run_batched<S>(
    events: &[Event],
    chunk: usize,
    mode: BatchMode,
    stage: S,
) -> (Vec<Event>, Vec<Gap>, PipelineReport)
where
    S: Stage<In = Event, Out = Event> + Send + 'static,
{
    let (sink, collected) = collect();
    let running = Pipeline::input("in", QueueConfig::new(Backpressure::Block, 1 << 20))
        .batched_stage("batched", mode, stage)
        .sink(sink)
        .spawn();
    for c in events.chunks(chunk.max(1)) {
        running.send(c.to_vec()).unwrap();
    }
    let report = running.finish().unwrap();
    (collected.items(), collected.gaps(), report)
}

#[test]
fn size_packets_are_exactly_n_events() {
    let events = common::slice("shapes_rotation");
    let (rec, packets) = recorder();
    let (out, gaps, report) = run_batched(&events, 777, BatchMode::Size(5000), rec);
    assert_eq!(out, events);
    assert!(gaps.is_empty());
    let sizes: Vec<usize> = packets.lock().unwrap().iter().map(|p| p.0).collect();
    assert_eq!(sizes, vec![5000, 5000, 5000, 5000]);
    let b = report.groups[0].batcher.as_ref().unwrap();
    assert_eq!(
        (b.packets, b.thinned, b.size_max(), b.size_p50()),
        (4, 0, 5000, 5000)
    );
}

#[test]
fn time_packets_span_less_than_the_period_and_start_a_period_apart() {
    let events = common::slice("boxes_rotation");
    let (rec, packets) = recorder();
    let (out, _, _) = run_batched(
        &events,
        1000,
        BatchMode::Time(TimeDelta::from_millis(1)),
        rec,
    );
    assert_eq!(out, events);
    let packets = packets.lock().unwrap();
    assert!(packets.iter().all(|p| p.1 < TimeDelta::from_millis(1)));
    // 13.3 ms of recording in 1 ms packets.
    assert!((13..=15).contains(&packets.len()), "{}", packets.len());
    // Consecutive packets start at least one period apart: reconstruct starts from the output.
    let mut starts = Vec::new();
    let mut i = 0;
    for p in packets.iter() {
        starts.push(out[i].t);
        i += p.0;
    }
    assert!(
        starts
            .windows(2)
            .all(|w| w[1] - w[0] >= TimeDelta::from_millis(1))
    );
}

#[test]
fn without_thinning_output_equals_the_stage_without_a_batcher() {
    let events = common::slice("dynamic_rotation");
    let expected = run_to_end(&mut baf(SensorSize::DAVIS240, 2000), &events);
    for mode in [
        BatchMode::Size(1234),
        BatchMode::Time(TimeDelta(700)),
        BatchMode::Size(1),
    ] {
        let (out, gaps, _) = run_batched(&events, 3000, mode, baf(SensorSize::DAVIS240, 2000));
        assert_eq!(out, expected, "{mode:?}");
        assert!(gaps.is_empty());
    }
    // The adaptive modes with γ = 1: ASAP with g_min = g_max = 1, the controller far below
    // capacity (it never thins when the stage keeps up).
    let asap = BatchMode::Asap(AsapParams {
        g_min: 1.0,
        g_max: 1.0,
        ..AsapParams::default()
    });
    let (out, gaps, _) = run_batched(&events, 3000, asap, baf(SensorSize::DAVIS240, 2000));
    assert_eq!(out, expected);
    assert!(gaps.is_empty());
    let (out, gaps, report) = run_batched(
        &events,
        3000,
        BatchMode::Controller(ControllerParams::default()),
        baf(SensorSize::DAVIS240, 2000),
    );
    assert_eq!(out, expected);
    assert!(gaps.is_empty());
    assert_eq!(report.groups[0].batcher.as_ref().unwrap().thinned, 0);
}

#[test]
fn asap_thins_and_accounts_for_every_thinned_event() {
    let events: Vec<Event> = (0..6)
        .flat_map(|_| common::slice("poster_rotation"))
        .enumerate()
        .map(|(i, e)| Event {
            t: Timestamp(i as i64 * 3),
            ..e
        })
        .collect();
    let (out, gaps, report) = run_batched(
        &events,
        4096,
        BatchMode::Asap(AsapParams {
            seed: 9,
            ..AsapParams::default()
        }),
        recorder().0,
    );
    let b = report.groups[0].batcher.as_ref().unwrap();
    let lost: u64 = gaps.iter().map(|g| g.lost).sum();
    assert_eq!(lost, b.thinned);
    assert_eq!(out.len() as u64 + lost, events.len() as u64);
    assert!(
        b.thinned > 0,
        "the published scheme keeps at most g_max = 0.8"
    );
    // Output is a subsequence of the input, in order: delivered and thinned are disjoint.
    let mut it = events.iter();
    assert!(out.iter().all(|e| it.any(|x| x == e)));
    assert!(b.gamma.iter().all(|(_, g)| (0.2..=0.8).contains(g)));
    assert!(b.size_max() <= 8000);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn any_mode_preserves_order_and_accounts_exactly(
        events in clustered_events(SensorSize::new(20, 20).unwrap(), 0..3000),
        chunk in 1usize..700,
        mode in prop_oneof![
            (1usize..900).prop_map(BatchMode::Size),
            (1i64..5000).prop_map(|us| BatchMode::Time(TimeDelta(us))),
            any::<u64>().prop_map(|seed| BatchMode::Asap(AsapParams { seed, s_min: 10, s_max: 300, ..AsapParams::default() })),
            any::<u64>().prop_map(|seed| BatchMode::Controller(ControllerParams { seed, s_min: 5, ..ControllerParams::default() })),
        ],
    ) {
        let (out, gaps, report) = run_batched(&events, chunk, mode, recorder().0);
        let lost: u64 = gaps.iter().map(|g| g.lost).sum();
        prop_assert_eq!(out.len() as u64 + lost, events.len() as u64);
        let mut it = events.iter();
        prop_assert!(out.iter().all(|e| it.any(|x| x == e)), "output is not an ordered subsequence");
        prop_assert!(out.windows(2).all(|w| w[0].t <= w[1].t));
        if matches!(mode, BatchMode::Size(_) | BatchMode::Time(_)) {
            prop_assert_eq!(&out, &events);
        }
        let stats = &report.groups[0];
        prop_assert_eq!(stats.stages[0].1.items_in, out.len() as u64);
        let b = stats.batcher.as_ref().unwrap();
        prop_assert_eq!(b.thinned, lost);
        prop_assert_eq!(b.input, events.len() as u64);
    }
}

/// A single-server queue on an injected clock, driving a [`Batcher`] as the runtime does: a
/// source releases packets of `SLICE` of events at the rate `rate(t)` (each born at its first
/// event's time and released at the end of its slice); the server takes them in order, pushes
/// them (with the events released behind them as the backlog), and spends `cost(k) × kept` on
/// the k-th packet — stretched by any preemption (an interval in which the server does not run)
/// it overlaps. Feedback is the wall time so measured, exactly as a preempted thread would see.
mod sim {
    use std::collections::VecDeque;
    use std::time::{Duration, Instant};

    use evstream::event::{Event, Timestamp};
    use evstream::runtime::{BatchMode, Batcher, BatcherStats, LatencyHistogram};

    pub const SLICE: Duration = Duration::from_micros(500);

    /// Thinned and input events by the birth time of their packet, per millisecond.
    pub struct Outcome {
        pub stats: BatcherStats,
        /// `(born ms, input, kept)` per packet.
        pub packets: Vec<(f64, usize, usize)>,
        /// Per delivered event: from its birth (its timestamp) to the end of its packet's
        /// processing.
        pub latency: LatencyHistogram,
    }

    impl Outcome {
        /// Input and kept events of packets born in `[from, to)` ms.
        pub fn between(&self, from: f64, to: f64) -> (usize, usize) {
            self.packets
                .iter()
                .filter(|p| p.0 >= from && p.0 < to)
                .fold((0, 0), |a, p| (a.0 + p.1, a.1 + p.2))
        }
    }

    /// Time at which `work` started at `now` ends, with the server absent during `preempt`.
    fn advance(mut now: Duration, work: Duration, preempt: &[(Duration, Duration)]) -> Duration {
        for &(s, len) in preempt {
            if now >= s && now < s + len {
                now = s + len;
            }
        }
        let mut end = now + work;
        for &(s, len) in preempt {
            if s >= now && s < end {
                end += len;
            }
        }
        end
    }

    pub fn run(
        mode: BatchMode,
        length: Duration,
        rate: impl Fn(Duration) -> f64,
        cost: impl Fn(u64) -> f64,
        preempt: &[(Duration, Duration)],
    ) -> Outcome {
        // The source's packets.
        let mut source: VecDeque<(Duration, Vec<Event>)> = VecDeque::new();
        let mut owed = 0.0;
        let mut born = Duration::ZERO;
        while born < length {
            owed += rate(born) * SLICE.as_secs_f64();
            let n = owed.floor() as usize;
            owed -= n as f64;
            let step = SLICE.as_micros() as i64;
            let t0 = born.as_micros() as i64;
            let items = (0..n)
                .map(|i| {
                    let t = t0 + (i as i64 * step) / n.max(1) as i64;
                    Event::new(Timestamp(t), (i % 16) as u16, 0, true)
                })
                .collect();
            source.push_back((born, items));
            born += SLICE;
        }
        let base = Instant::now();
        let mut b = Batcher::new(mode);
        let mut now = Duration::ZERO;
        let mut k = 0u64;
        let mut packets = Vec::new();
        let mut latency = LatencyHistogram::new();
        let mut serve = |b: &mut Batcher<Event>, now: &mut Duration| {
            while let Some(batch) = b.next_batch() {
                let work = Duration::from_secs_f64(cost(k) * batch.items.len() as f64);
                k += 1;
                let end = advance(*now, work, preempt);
                b.feedback(end - *now, batch.items.len());
                *now = end;
                for e in &batch.items {
                    latency.record(end - Duration::from_micros(e.t.0 as u64), 1);
                }
                let born_ms = batch.born.duration_since(base).as_secs_f64() * 1e3;
                packets.push((born_ms, batch.input, batch.items.len()));
            }
        };
        while let Some((born, _)) = source.front() {
            let released = *born + SLICE;
            if released > now {
                // Idle until the next release, unless the batcher's deadline comes first.
                match b.deadline().map(|d| d.duration_since(base)) {
                    Some(d) if d < released => {
                        now = now.max(d);
                        b.poll(base + now);
                        serve(&mut b, &mut now);
                        continue;
                    }
                    _ => now = released,
                }
            }
            let (born, items) = source.pop_front().unwrap();
            let backlog = source
                .iter()
                .take_while(|(b, _)| *b + SLICE <= now)
                .map(|(_, items)| items.len())
                .sum();
            b.push(&items, base + born, base + now, backlog);
            serve(&mut b, &mut now);
        }
        if let Some(batch) = b.finish(base + now) {
            packets.push((length.as_secs_f64() * 1e3, batch.input, batch.items.len()));
        }
        Outcome {
            stats: b.stats().clone(),
            packets,
            latency,
        }
    }
}

const RATE: f64 = 300_000.0;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Below capacity (utilisation ≤ 0.7), preemptions of up to 20 ms (the server absent, its
    /// packet's measured time stretched) and one packet in eight costing up to 2× thin nothing:
    /// the backlog they leave drains on its own (the hysteresis sees it shrink), and the cost
    /// window (≈ 100 ms of service) rises by at most 20% per preemption.
    #[test]
    fn short_preemptions_below_capacity_thin_nothing(
        utilisation in 0.05f64..0.7,
        preemptions in proptest::collection::vec((0u64..1000, 0u64..=20), 0..4),
        noisy in proptest::collection::vec((0u64..8, 1.0f64..2.0), 64),
        seed in any::<u64>(),
    ) {
        // Preemptions at least 250 ms apart: each backlog drains before the next.
        let preempt: Vec<(Duration, Duration)> = preemptions
            .iter()
            .enumerate()
            .map(|(i, &(at, len))| {
                (Duration::from_millis(i as u64 * 250 + at % 200), Duration::from_millis(len))
            })
            .collect();
        let base_cost = utilisation / RATE;
        let out = sim::run(
            BatchMode::Controller(ControllerParams { seed, ..ControllerParams::default() }),
            Duration::from_millis(1000),
            |_| RATE,
            |k| {
                let (slot, factor) = noisy[(k / 8) as usize % noisy.len()];
                if k % 8 == slot { base_cost * factor } else { base_cost }
            },
            &preempt,
        );
        prop_assert_eq!(out.stats.thinned, 0);
        prop_assert_eq!(out.stats.thinning_episodes, 0);
        prop_assert_eq!(out.stats.input, out.packets.iter().map(|p| p.1 as u64).sum::<u64>());
    }
}

/// A sustained overload (2× capacity for 500 ms between two stretches at half capacity) is
/// thinned to ρ·capacity/rate once the hysteresis engages, in one episode, and nothing is
/// thinned before it or once it has been released after it.
#[test]
fn a_sustained_overload_thins_to_the_target_in_one_episode() {
    let cost = 1.0 / RATE; // capacity = RATE
    let rate = |t: Duration| {
        if (300..800).contains(&t.as_millis()) {
            2.0 * RATE
        } else {
            0.5 * RATE
        }
    };
    for rho in [0.8, 0.95] {
        let out = sim::run(
            BatchMode::Controller(ControllerParams::with_target(rho)),
            Duration::from_millis(1300),
            rate,
            |_| cost,
            &[],
        );
        assert_eq!(out.stats.thinning_episodes, 1, "ρ = {rho}");
        let (input, kept) = out.between(0.0, 300.0);
        assert_eq!(input, kept, "nothing thinned before the overload");
        // After the engage transient and the drain of the backlog it built.
        let (input, kept) = out.between(400.0, 800.0);
        let fraction = kept as f64 / input as f64;
        let target = rho * 0.5;
        assert!(
            (fraction - target).abs() <= 0.1 * target,
            "ρ = {rho}: kept {fraction:.3}, target {target:.3}"
        );
        // γ climbs back as the rate's moving average (10 ms windows, weight 0.2) forgets the
        // overload, ≈ 80 ms; then thinning is released.
        let (input, kept) = out.between(900.0, 1300.0);
        assert_eq!(input, kept, "ρ = {rho}: nothing thinned after the overload");
    }
}

/// A stage whose cost per event rises as it fills its state (a denoiser passes more once its map
/// has neighbours: here the first packets cost a tenth of the steady cost, ramping up over ten
/// packets), overloaded 2× from the start: the cheap first packets must not stand for the cost
/// for long. Thinning engages within 30 ms and then holds ρ·capacity/rate.
#[test]
fn a_stage_that_gets_dearer_as_it_warms_up_is_thinned_soon() {
    let steady = 1.0 / RATE; // capacity = RATE
    let out = sim::run(
        BatchMode::Controller(ControllerParams::default()),
        Duration::from_millis(600),
        |_| 2.0 * RATE,
        |k| steady * (0.1 + 0.9 * (k as f64 / 10.0).min(1.0)),
        &[],
    );
    assert_eq!(out.stats.thinning_episodes, 1);
    let first_thinned = out
        .packets
        .iter()
        .find(|p| p.2 < p.1)
        .map(|p| p.0)
        .expect("thinned");
    assert!(
        first_thinned < 30.0,
        "first thinned packet born at {first_thinned:.1} ms"
    );
    let (input, kept) = out.between(150.0, 600.0);
    let fraction = kept as f64 / input as f64;
    assert!(
        (fraction - 0.4).abs() <= 0.04,
        "kept {fraction:.3}, target 0.4"
    );
}

/// An abrupt overload from zero (no warm-up at a lower rate), at 1.1×, 1.2×, 1.5×, 2×, 4× and
/// 8× capacity, with a stage whose first packets are cheap (as a denoiser with an empty map)
/// and with one of constant cost: thinning engages and sheds the backlog of the onset soon
/// enough that the p99 latency of the delivered events over a 2 s run (as
/// `examples/asap_overload.rs` replays) — onset included — stays within two packet spans
/// (median), and the kept fraction after the onset is within 10% of ρ·capacity/rate.
///
/// Before the fast cost window, the first rate estimate after 0.5 ms of birth time and the
/// short packets while an overload is being established (`runtime::asap`'s docs), p99 was 2.95
/// / 2.18 spans at 1.2× / 1.5× with the cost ramp (engaged at 41.5 / 23 ms) and 2.56 spans at
/// 8× with a constant cost (the first rate estimate took 2 ms of birth time, 16 ms of service);
/// then 1.86–1.92 everywhere (engaged at 26.5 / 17.5 ms and 0.5 ms) with whole packets, and
/// 1.22 with packets handed on in four parts ([`ControllerParams::parts`]), which the test
/// asserts (≤ 1.5), with whole packets still within two spans but above 1.4× that. With
/// `shed_after_packets: None` (the backlog of the onset drained over τ, not shed) p99 is
/// 1.22 / 1.28 / 1.86 spans at 2× / 4× / 8× (with the cost ramp): `s_min` packets while the
/// cost estimate is young keep the onset backlog of a moderate overload small, and from 8× it
/// is the shedding that keeps it off the tail (before those short packets: 1.6–1.9 spans from
/// 2× up without shedding).
#[test]
fn an_abrupt_overload_keeps_p99_latency_within_two_packet_spans() {
    let steady = 1.0 / RATE; // capacity = RATE
    for ramp in [true, false] {
        let cost = move |k: u64| {
            if ramp {
                steady * (0.1 + 0.9 * (k as f64 / 10.0).min(1.0))
            } else {
                steady
            }
        };
        for load in [1.1, 1.2, 1.5, 2.0, 4.0, 8.0] {
            let out = sim::run(
                BatchMode::Controller(ControllerParams::default()),
                Duration::from_millis(2000),
                |_| load * RATE,
                cost,
                &[],
            );
            let p99 = out.latency.quantile_us(0.99) as f64;
            let span = out.stats.span_p50_us() as f64;
            assert!(
                p99 <= 1.5 * span,
                "{load}× (ramp {ramp}): p99 {p99} µs, span p50 {span} µs, max {} µs",
                out.latency.summary().max_us
            );
            assert_eq!(out.stats.thinning_episodes, 1, "{load}× (ramp {ramp})");
            assert!(
                out.stats.shed > 0 && out.stats.shed <= out.stats.thinned,
                "{load}× (ramp {ramp}): shed {} of {} thinned",
                out.stats.shed,
                out.stats.thinned
            );
            let (input, kept) = out.between(100.0, 2000.0);
            let fraction = kept as f64 / input as f64;
            let target = 0.8 / load;
            assert!(
                (fraction - target).abs() <= 0.1 * target,
                "{load}× (ramp {ramp}): kept {fraction:.3}, target {target:.3}"
            );
            if !ramp || load < 2.0 {
                continue;
            }
            let unshed = sim::run(
                BatchMode::Controller(ControllerParams {
                    shed_after_packets: None,
                    ..ControllerParams::default()
                }),
                Duration::from_millis(2000),
                |_| load * RATE,
                cost,
                &[],
            );
            assert_eq!(unshed.stats.shed, 0, "{load}×: shedding off");
            let p99_unshed = unshed.latency.quantile_us(0.99) as f64;
            // Short packets while the cost estimate is young keep the onset backlog of a
            // moderate overload small; from 8× it is the shedding that keeps it off the tail.
            let factor = if load >= 8.0 { 1.2 } else { 1.0 };
            assert!(
                p99_unshed >= factor * p99,
                "{load}×: without shedding p99 {p99_unshed} µs, with {p99} µs"
            );
            // Whole packets (one part): the events of a packet's start wait for all of it.
            let whole = sim::run(
                BatchMode::Controller(ControllerParams {
                    parts: 1,
                    ..ControllerParams::default()
                }),
                Duration::from_millis(2000),
                |_| load * RATE,
                cost,
                &[],
            );
            let p99_whole = whole.latency.quantile_us(0.99) as f64;
            assert!(
                p99_whole > 1.4 * p99 && p99_whole <= 2.0 * span,
                "{load}×: whole packets p99 {p99_whole} µs, in parts {p99} µs, span {span} µs"
            );
        }
    }
}

/// Controller packets close on time: span at most T of birth time, and a held packet closes at
/// its deadline when no more input comes.
#[test]
fn controller_packets_close_on_their_time_span() {
    let out = sim::run(
        BatchMode::Controller(ControllerParams::default()),
        Duration::from_millis(200),
        |_| 20_000.0, // 40 events per 2 ms: far below s_min = 256, so only the span closes
        |_| 1e-6,
        &[],
    );
    assert_eq!(out.stats.thinned, 0);
    // Packets span one T = 2 ms of birth time (4 slices); event-time span just under it.
    let p99 = out.stats.span_p99_us();
    assert!((1400..=2000).contains(&p99), "span p99 {p99} µs");
    let sizes: Vec<usize> = out.packets.iter().map(|p| p.1).collect();
    assert!(
        sizes[1..sizes.len() - 1].iter().all(|&n| n == 40),
        "{sizes:?}"
    );
}

/// The same 20 ms preemption at utilisation 0.7: without the hysteresis (engage as soon as the
/// demand exceeds ρ) the controller thins; with the defaults it does not.
#[test]
fn the_hysteresis_is_what_keeps_a_preemption_from_thinning() {
    let run = |params: ControllerParams| {
        sim::run(
            BatchMode::Controller(params),
            Duration::from_millis(500),
            |_| RATE,
            |_| 0.7 / RATE,
            &[(Duration::from_millis(200), Duration::from_millis(20))],
        )
        .stats
    };
    let eager = run(ControllerParams {
        engage_utilisation: 0.8,
        engage_packets: 1,
        engage_backlog_after: Duration::ZERO,
        ..ControllerParams::default()
    });
    assert!(
        eager.thinned > 0 && eager.thinning_episodes >= 1,
        "{} {}",
        eager.thinned,
        eager.thinning_episodes
    );
    let default = run(ControllerParams::default());
    assert_eq!((default.thinned, default.thinning_episodes), (0, 0));
}
