//! Adaptive batching under overload: a real recording replayed at 0.5×, 0.8×, 0.95×, 1×, 2×, 4×
//! and 8× the pipeline's capacity through BAF → a calibrated 2 µs/event stage (standing in for
//! corner detection), batched by ASAP (the published scheme), evstream's controller (`auto`,
//! ρ = 0.8; the same without shedding; and with ρ = 0.95), fixed TIME (1 ms) and fixed SIZE
//! (5000), side by side on the same runs.
//!
//!     cargo run --release --example asap_overload [-- --seconds S] [--batchers auto,asap,…]
//!
//! `--batchers` keeps only the named rows (names as printed: `asap`, `auto`, `auto no-shed`
//! (the controller without shedding the onset backlog), `auto ρ=0.95`, `time:1ms`,
//! `size:5000`). Loads 0.8× and 0.95× check that nothing is thinned just below
//! capacity.
//! Every run replays S seconds of wall time (default 2): load × capacity × S events, released
//! by the source in slices of 250 µs of wall time. Per run it prints:
//!
//! - `kept` next to `cap/rate` (capacity measured on the whole stream ÷ input rate) and
//!   `capK/rate`: the pipeline's capacity **at the events it was actually fed** — measured after
//!   the run by timing the same pipeline, fresh, on the kept events alone (thinning changes what
//!   BAF passes and so what each kept event costs) — ÷ input rate. `kept/(capK/rate)` is the
//!   kept fraction against that capacity, `kept/(ρ·capK/rate)` against the controller's own
//!   target (it keeps utilisation at ρ by design). Both are 1.0 when on target.
//! - latency per event, from the instant the event was due from the sensor (its replay time)
//!   to when the output packet holding it reached the sink (exact nearest-rank quantiles of
//!   every event's latency, not histogram buckets: p50 / p99 / max; p99 also over the
//!   events due after the first 0.25 s, past the start transient of thinning), and the
//!   pipeline's own per-packet figure (p99 from the packet's *oldest* input event, an upper
//!   bound).
//! - packet spans in wall time (event-time span ÷ replay speed; p50 / p99; the p50 is the lower
//!   end of its histogram bucket, ≤ 1/16 below the true median) and p99 latency in units of
//!   that median span (so an upper bound of the ratio). The spans are the controller's packets;
//!   with [`ControllerParams::parts`] the stage is handed each packet in parts.
//! - the input queue's high-water mark (memory).
//!
//! The input queue is `Block` with a capacity of one million events, so without thinning an
//! overloaded pipeline makes the replay fall behind the sensor and latency grows with the
//! recording — which is what batching with thinning exists to prevent.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::io::ecd::EcdReader;
use evstream::runtime::{
    Backpressure, BatchMode, ControllerParams, Discard, Flow, PacedReplay, Packet, PacketSink,
    Pipeline, QueueConfig, feed, run_inline,
};
use evstream::stage::Stage;
use evstream::testing::PassThrough;

/// Records every output event's latency from the instant it was due from the sensor: over the
/// whole run, and over the events due after the first [`SETTLED`] (past the start transient).
struct PerEventLatency {
    start: Instant,
    t0: Timestamp,
    speed: f64,
    /// Every output event's latency in µs, exact (no histogram buckets): all of them, and
    /// those due after [`SETTLED`].
    latencies: Arc<Mutex<[Vec<u32>; 2]>>,
    timeline: Option<Timeline>,
}

/// p50, p99 and max of `us` (the nearest-rank quantiles, exact), in ms.
fn exact_summary(us: &mut [u32]) -> (f64, f64, f64) {
    if us.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    us.sort_unstable();
    let rank = |q: f64| ((q * us.len() as f64).ceil() as usize).clamp(1, us.len()) - 1;
    let ms = |v: u32| f64::from(v) / 1e3;
    (ms(us[rank(0.5)]), ms(us[rank(0.99)]), ms(us[us.len() - 1]))
}

/// One row of a run's per-packet timeline (`--timeline PREFIX`): times in µs since the run's
/// start (when its first event is due).
#[derive(Clone, Copy, Debug)]
enum Mark {
    /// The stage began a packet of `n` kept events, due `first`..`last`.
    Start {
        at: i64,
        n: usize,
        first: i64,
        last: i64,
    },
    /// The stage finished it with `n` output events.
    End { at: i64, n: usize },
    /// The sink got an output packet of `n` events, due `first`..`last`.
    Sink {
        at: i64,
        n: usize,
        first: i64,
        last: i64,
    },
}

/// The per-packet timeline of one run, and how to read instants into it.
#[derive(Clone)]
struct Timeline {
    start: Instant,
    t0: Timestamp,
    speed: f64,
    marks: Arc<Mutex<Vec<Mark>>>,
}

impl Timeline {
    fn us(&self, at: Instant) -> i64 {
        if at >= self.start {
            at.duration_since(self.start).as_micros() as i64
        } else {
            -(self.start.duration_since(at).as_micros() as i64)
        }
    }

    fn due_us(&self, e: &Event) -> i64 {
        ((e.t - self.t0).as_micros() as f64 / self.speed) as i64
    }

    fn push(&self, mark: Mark) {
        self.marks.lock().unwrap().push(mark);
    }

    /// Writes the marks as CSV: `kind,at_us,n,first_due_us,last_due_us`.
    fn write(&self, path: &str) -> std::io::Result<()> {
        use std::io::Write;
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(f, "kind,at_us,n,first_due_us,last_due_us")?;
        for m in self.marks.lock().unwrap().iter() {
            match *m {
                Mark::Start { at, n, first, last } => writeln!(f, "start,{at},{n},{first},{last}")?,
                Mark::End { at, n } => writeln!(f, "end,{at},{n},,")?,
                Mark::Sink { at, n, first, last } => writeln!(f, "sink,{at},{n},{first},{last}")?,
            }
        }
        f.flush()
    }
}

/// Wall time after which a run counts as settled.
const SETTLED: Duration = Duration::from_millis(250);

impl PacketSink<Event> for PerEventLatency {
    fn packet(&mut self, items: &[Event]) -> Flow {
        let now = Instant::now();
        if let (Some(tl), Some(first), Some(last)) = (&self.timeline, items.first(), items.last()) {
            tl.push(Mark::Sink {
                at: tl.us(now),
                n: items.len(),
                first: tl.due_us(first),
                last: tl.due_us(last),
            });
        }
        let mut l = self.latencies.lock().unwrap();
        for e in items {
            let offset = (e.t - self.t0).as_micros().max(0) as f64 / self.speed;
            let due = self.start + Duration::from_micros(offset as u64);
            let latency = now.saturating_duration_since(due).as_micros();
            let latency = u32::try_from(latency).unwrap_or(u32::MAX);
            l[0].push(latency);
            if due >= self.start + SETTLED {
                l[1].push(latency);
            }
        }
        Flow::Continue
    }
}

fn pipeline_stage() -> impl Stage<In = Event, Out = Event> + Send + 'static {
    BackgroundActivity::new(SensorSize::DAVIS240, BafParams::default())
        .unwrap()
        .then(PassThrough::spinning(Duration::from_micros(2)))
}

/// Events per second the pipeline processes of `events`, fed as fast as possible on one thread.
fn capacity_on(events: &[Event]) -> f64 {
    let mut stage = pipeline_stage();
    let source = events
        .chunks(4096)
        .map(|c| Ok::<_, ()>(Packet::new(c.to_vec())));
    let started = Instant::now();
    run_inline(&mut stage, source, &mut Discard::default()).unwrap();
    events.len() as f64 / started.elapsed().as_secs_f64()
}

/// The bundled boxes_rotation slice (13 ms, 2.3 M ev/s) repeated to `n` events.
fn recording(n: usize) -> Vec<Event> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/ecd/boxes_rotation/events.txt"
    );
    let base: Vec<Event> = EcdReader::open(path)
        .unwrap()
        .flat_map(Result::unwrap)
        .collect();
    let span = base.last().unwrap().t - base[0].t + TimeDelta(50);
    (0..n)
        .map(|i| {
            let e = base[i % base.len()];
            Event {
                t: e.t + span * (i / base.len()) as i64,
                ..e
            }
        })
        .collect()
}

fn main() {
    let seconds: f64 = std::env::args()
        .skip_while(|a| a != "--seconds")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(2.0);
    let only: Option<Vec<String>> = std::env::args()
        .skip_while(|a| a != "--batchers")
        .nth(1)
        .map(|v| v.split(',').map(str::to_string).collect());
    let timeline_prefix: Option<String> = std::env::args().skip_while(|a| a != "--timeline").nth(1);
    let sample = recording(300_000);
    let native_rate = sample.len() as f64 / (sample.last().unwrap().t - sample[0].t).as_secs_f64();
    let capacity = capacity_on(&sample);
    let events = recording((8.0 * capacity * seconds) as usize);
    println!(
        "recording: bundled boxes_rotation repeated, {:.2} M ev/s native; pipeline capacity {:.3} M ev/s; {seconds} s of wall time per run\n",
        native_rate / 1e6,
        capacity / 1e6
    );
    println!(
        "| load | batcher | kept | cap/rate | capK/rate | kept/(capK/rate) | kept/(ρ·capK/rate) | thinned | episodes | latency p50 / p99 / max | p99 after 0.25 s | pipeline p99 (oldest) | span p50 / p99 | p99/span | max queued | packets p50 / max | busy | wall |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let modes: [(&str, BatchMode, f64); 6] = [
        ("asap", "asap".parse().unwrap(), 1.0),
        ("auto", "auto".parse().unwrap(), 0.8),
        // The same without shedding the onset backlog (drained over τ instead): the A/B of
        // `ControllerParams::shed_after_packets` in the same run.
        (
            "auto no-shed",
            BatchMode::Controller(ControllerParams {
                shed_after_packets: None,
                ..ControllerParams::default()
            }),
            0.8,
        ),
        (
            "auto ρ=0.95",
            BatchMode::Controller(ControllerParams::with_target(0.95)),
            0.95,
        ),
        ("time:1ms", "time:1ms".parse().unwrap(), 1.0),
        ("size:5000", "size:5000".parse().unwrap(), 1.0),
    ];
    for load in [0.5, 0.8, 0.95, 1.0, 2.0, 4.0, 8.0] {
        let speed = load * capacity / native_rate;
        let events = &events[..(load * capacity * seconds) as usize];
        let rate = load * capacity;
        for (name, batch, rho) in modes {
            if only
                .as_ref()
                .is_some_and(|only| !only.iter().any(|o| o == name))
            {
                continue;
            }
            let kept_events = Arc::new(Mutex::new(Vec::with_capacity(events.len())));
            let latencies = Arc::new(Mutex::new([
                Vec::with_capacity(events.len()),
                Vec::with_capacity(events.len()),
            ]));
            let start = Instant::now() + Duration::from_millis(5);
            let timeline = timeline_prefix.as_ref().map(|_| Timeline {
                start,
                t0: events[0].t,
                speed,
                marks: Arc::new(Mutex::new(Vec::new())),
            });
            let sink = PerEventLatency {
                start,
                t0: events[0].t,
                speed,
                latencies: Arc::clone(&latencies),
                timeline: timeline.clone(),
            };
            // Copies what the pipeline is fed (the events the batcher kept) for the offline
            // capacity measurement.
            let tap = {
                let kept = Arc::clone(&kept_events);
                let tl = timeline.clone();
                PassThrough::new("tap", move |p: &[Event]| {
                    if let Some(tl) = &tl {
                        // An empty packet (everything thinned) has no due times: -1.
                        let due = |e: Option<&Event>| e.map_or(-1, |e| tl.due_us(e));
                        tl.push(Mark::Start {
                            at: tl.us(Instant::now()),
                            n: p.len(),
                            first: due(p.first()),
                            last: due(p.last()),
                        });
                    }
                    kept.lock().unwrap().extend_from_slice(p)
                })
            };
            // Marks the end of each packet's processing (timeline only).
            let end_tap = {
                let tl = timeline.clone();
                PassThrough::new("end", move |p: &[Event]| {
                    if let Some(tl) = &tl {
                        tl.push(Mark::End {
                            at: tl.us(Instant::now()),
                            n: p.len(),
                        });
                    }
                })
            };
            let running = Pipeline::input("input", QueueConfig::new(Backpressure::Block, 1 << 20))
                .batched_stage("pipeline", batch, tap.then(pipeline_stage()).then(end_tap))
                .sink(sink)
                .spawn();
            let packets = events.chunks(1024).map(|c| Ok::<_, ()>(c.to_vec()));
            // Slices of 250 µs of wall time.
            let slice = TimeDelta(((250.0 * speed) as i64).max(1));
            let source = PacedReplay::new(packets, Some(speed))
                .slice(slice)
                .starting_at(start);
            feed(source, running.sender()).unwrap();
            let report = running.finish().unwrap();
            let wall = start.elapsed().as_secs_f64();
            if let (Some(prefix), Some(tl)) = (&timeline_prefix, &timeline) {
                let path = format!("{prefix}{load}x-{}.csv", name.replace([' ', '='], "_"));
                if let Err(e) = tl.write(&path) {
                    eprintln!("cannot write {path}: {e}");
                }
            }
            let b = report.groups[0].batcher.clone().unwrap();
            let kept = 1.0 - b.thinned as f64 / b.input as f64;
            let kept_events = std::mem::take(&mut *kept_events.lock().unwrap());
            let cap_kept = if b.thinned > 0 {
                capacity_on(&kept_events)
            } else {
                capacity
            };
            let (lat, settled) = {
                let mut l = latencies.lock().unwrap();
                let [all, late] = &mut *l;
                (exact_summary(all), exact_summary(late))
            };
            // The lower bound of the median span's histogram bucket (≤ 1/16 below it): the
            // latency per span is then an upper bound.
            let span_p50 = b.spans.quantile_lower_us(0.5) as f64 / speed / 1e3;
            let span_p99 = b.span_p99_us() as f64 / speed / 1e3;
            println!(
                "| {load}× | {name} | {kept:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {} | {} | {:.1} / {:.1} / {:.0} ms | {:.1} ms | {:.1} ms | {span_p50:.2} / {span_p99:.2} ms | {:.1} | {} | {} / {} | {:.2} | {wall:.2} s |",
                (capacity / rate).min(1.0),
                cap_kept / rate,
                kept / (cap_kept / rate).min(1.0),
                kept / (rho * cap_kept / rate).min(1.0),
                b.thinned,
                b.thinning_episodes,
                lat.0,
                lat.1,
                lat.2,
                settled.1,
                report.latency.p99_us / 1e3,
                lat.1 / span_p50,
                report.queues[0].counts.high_water,
                b.size_p50(),
                b.size_max(),
                report.groups[0].busy.as_secs_f64() / wall,
            );
        }
    }
}
